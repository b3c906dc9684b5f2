#pragma once
// Small helpers shared by the libav reader and writer (internal to sr_io).
#include <string>

extern "C" {
#include <libavutil/error.h>
}

namespace sr::av {

inline std::string error_string(int err) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {0};
  if (av_strerror(err, buf, sizeof(buf)) < 0) return "libav error " + std::to_string(err);
  return buf;
}

}  // namespace sr::av
