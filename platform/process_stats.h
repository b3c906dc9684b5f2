#pragma once
// What the OS tells about this process: clocks and memory.
#include <cstdint>

namespace sr::platform {

// Monotonic seconds (CLOCK_MONOTONIC), for stage timing.
double monotonic_seconds();
// Peak resident set size of this process so far, in MiB (getrusage).
double peak_rss_mib();
// True when file descriptor `fd` is a terminal.
bool is_terminal(int fd);

}  // namespace sr::platform
