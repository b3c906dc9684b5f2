#include "io/layout_signal.h"

#include <cstddef>
#include <cstring>

extern "C" {
#include <libavutil/dict.h>
#include <libavutil/stereo3d.h>
}

namespace sr {

std::optional<StereoLayout> layout_from_tag(const AVDictionary* tags) {
  // av_dict_get is case-insensitive by default: Matroska stores tags upper case.
  const AVDictionaryEntry* e = av_dict_get(tags, "stereo_layout", nullptr, 0);
  if (!e || !e->value) return std::nullopt;
  return parse_stereo_layout(e->value);
}

std::optional<StereoLayout> layout_from_stereo3d(const uint8_t* data, std::size_t size, Size frame) {
  if (!data || size < sizeof(AVStereo3D)) return std::nullopt;
  // Read the type as an int: side data from a file is not trusted to hold a
  // valid enumerator (loading one that is not would be undefined), and a
  // memcpy needs no alignment.
  int type = 0;
  std::memcpy(&type, data + offsetof(AVStereo3D, type), sizeof(type));
  const double aspect = frame.height > 0 ? static_cast<double>(frame.width) / frame.height : 0.0;
  const bool half = aspect >= 1.70 && aspect <= 1.80;
  switch (type) {
    case AV_STEREO3D_2D: return StereoLayout::kMono;
    case AV_STEREO3D_SIDEBYSIDE: return half ? StereoLayout::kSbsHalf : StereoLayout::kSbs;
    case AV_STEREO3D_TOPBOTTOM: return half ? StereoLayout::kTabHalf : StereoLayout::kTab;
    default: return std::nullopt;  // frame sequence, checkerboard, ...: not a layout we split
  }
}

std::optional<StereoLayout> signalled_layout(const AVDictionary* stream_tags, const AVDictionary* container_tags,
                                             const uint8_t* stereo3d, std::size_t stereo3d_size, Size frame) {
  if (auto l = layout_from_tag(stream_tags)) return l;
  if (auto l = layout_from_tag(container_tags)) return l;
  return layout_from_stereo3d(stereo3d, stereo3d_size, frame);
}

}  // namespace sr
