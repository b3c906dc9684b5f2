#pragma once
// Names for the threads the library starts ("sr-decode", "sr-analysis", ...),
// so that top -H, perf, gdb and /proc/PID/task/*/comm tell them apart in a
// player's process instead of showing each as the program's name.
#include <thread>

namespace sr::platform {

// Names `thread` (just started: from the thread that started it, so the name
// is set when the call returns, with no race against the thread's start). At
// most 15 characters are kept (the kernel's limit for a thread's comm). Does
// nothing where the OS has no such name.
void name_thread(std::thread& thread, const char* name);

}  // namespace sr::platform
