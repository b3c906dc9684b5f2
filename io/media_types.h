#pragma once
#include <cstdint>
#include <optional>

#include "platform/stereo_layout.h"

namespace sr {

struct Rational {
  int num = 0, den = 1;
  double to_double() const { return den ? static_cast<double>(num) / den : 0.0; }
  bool operator==(const Rational&) const = default;
};

// What the reader learned about the video stream at open.
struct VideoStreamInfo {
  Size size;                    // coded frame size (the packed frame)
  Rational frame_rate{25, 1};   // average frame rate (25/1 when unknown)
  Rational time_base{1, 25};    // of the pts that read_video() returns
  int64_t frame_count = -1;     // from the container or duration; -1 if unknown
  // Packing found in libav's stereo3d side data (Matroska StereoMode, MP4
  // st3d), or a `stereo_layout` metadata tag written by this project (which
  // also tells half from full). Empty when the stream says nothing.
  std::optional<StereoLayout> signalled_layout;
  bool has_audio = false;
  bool is_image = false;        // a still image (PNG, JPEG): one-frame clip
  // The stream decodes to 8-bit 4:2:0 (yuv420p): its pictures can be read
  // in place, with no conversion (VideoReader::read_video with a keep frame).
  bool native_420 = false;
};

}  // namespace sr
