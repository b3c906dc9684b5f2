#pragma once
// What the OS tells about this process: clocks and memory.
#include <cstdint>

namespace sr::platform {

// Monotonic seconds (CLOCK_MONOTONIC), for stage timing.
double monotonic_seconds();
// Peak resident set size of this process so far, in MiB (getrusage).
double peak_rss_mib();
// The C library's heap: bytes its arenas hold from the system, of which in
// use and free (glibc mallinfo2; zeros elsewhere). Free bytes inside the
// arenas that cannot be returned are fragmentation: they are what a long
// stream's RSS grows by when no live allocation does.
struct HeapStats {
  double arena_mib = 0, in_use_mib = 0, free_mib = 0;
};
HeapStats heap_stats();
// For a long-running player process (the command-line program calls it
// first thing, before any thread starts; a host that embeds the library
// decides for itself): one malloc arena for every thread and no fastbins.
// libav's decoder and demuxer threads allocate and free ~100 small blocks
// a frame; per-thread arenas and fastbins left free chunks behind that
// nothing reused, and the 20000-frame soak's RSS grew past its 2 MiB bound
// (2.25 MiB). On a 4000-frame run, growth after frame 300: 0.88 MiB as
// glibc defaults, 0.50 with one arena, 0.62 without fastbins, 0.38 both.
void configure_heap_for_streaming();
// The CPUs this process may run on (its affinity mask, so a taskset or a
// container's cpuset counts, not the machine's total); at least 1.
int usable_cpu_count();
// True when file descriptor `fd` is a terminal.
bool is_terminal(int fd);

}  // namespace sr::platform
