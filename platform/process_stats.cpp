#include "platform/process_stats.h"

#include <sched.h>
#include <sys/resource.h>
#if defined(__GLIBC__)
#include <malloc.h>
#endif
#include <time.h>
#include <unistd.h>

namespace sr::platform {

double monotonic_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<double>(ts.tv_sec) + ts.tv_nsec * 1e-9;
}

int usable_cpu_count() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof set, &set) == 0) {
    const int n = CPU_COUNT(&set);
    if (n > 0) return n;
  }
  const long online = sysconf(_SC_NPROCESSORS_ONLN);
  return online > 0 ? static_cast<int>(online) : 1;
}

double peak_rss_mib() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;  // Linux reports kilobytes
}

HeapStats heap_stats() {
  HeapStats h;
#if defined(__GLIBC__) && (__GLIBC__ > 2 || __GLIBC_MINOR__ >= 33)
  const struct mallinfo2 mi = mallinfo2();  // sums every arena
  constexpr double kMiB = 1024.0 * 1024.0;
  h.arena_mib = static_cast<double>(mi.arena) / kMiB;
  h.in_use_mib = static_cast<double>(mi.uordblks) / kMiB;
  h.free_mib = static_cast<double>(mi.fordblks) / kMiB;
#endif
  return h;
}

void configure_heap_for_streaming() {
#if defined(__GLIBC__)
  mallopt(M_ARENA_MAX, 1);
  mallopt(M_MXFAST, 0);
#endif
}

bool is_terminal(int fd) { return isatty(fd) == 1; }

}  // namespace sr::platform
