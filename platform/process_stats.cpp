#include "platform/process_stats.h"

#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

namespace sr::platform {

double monotonic_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<double>(ts.tv_sec) + ts.tv_nsec * 1e-9;
}

double peak_rss_mib() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;  // Linux reports kilobytes
}

bool is_terminal(int fd) { return isatty(fd) == 1; }

}  // namespace sr::platform
