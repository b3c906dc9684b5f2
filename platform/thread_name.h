#pragma once
// Names for the threads the library starts ("sr-decode", "sr-analysis", ...),
// so that top -H, perf, gdb and /proc/PID/task/*/comm tell them apart in a
// player's process instead of showing each as the program's name.
#include <thread>
#include <utility>

namespace sr::platform {

// Names `thread` (just started: from the thread that started it, so the name
// is set when the call returns, with no race against the thread's start). At
// most 15 characters are kept (the kernel's limit for a thread's comm). Does
// nothing where the OS has no such name.
void name_thread(std::thread& thread, const char* name);

// Starts a thread running f(args...), named `name` (name_thread) when this
// returns; throws std::system_error as std::thread does. How the library
// starts its threads, so none goes unnamed.
template <class F, class... Args>
std::thread start_named_thread(const char* name, F&& f, Args&&... args) {
  std::thread thread(std::forward<F>(f), std::forward<Args>(args)...);
  name_thread(thread, name);
  return thread;
}

}  // namespace sr::platform
