#include "io/libav_log.h"

#include <cstdlib>
#include <cstring>

extern "C" {
#include <libavutil/log.h>
}

namespace sr {

void configure_libav_logging() {
  int level = AV_LOG_QUIET;
  if (const char* name = std::getenv("STEREORETARGET_LIBAV_LOG")) {
    if (!std::strcmp(name, "error")) level = AV_LOG_ERROR;
    else if (!std::strcmp(name, "warning")) level = AV_LOG_WARNING;
    else if (!std::strcmp(name, "info")) level = AV_LOG_INFO;
    else if (!std::strcmp(name, "debug")) level = AV_LOG_DEBUG;
  }
  av_log_set_level(level);
}

}  // namespace sr
