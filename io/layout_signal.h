#pragma once
// What a stream says about how its eyes are packed, decided from the bytes
// libav hands over: our own `stereo_layout` tag (stream, then container) and
// the AVStereo3D side data (Matroska StereoMode, MP4 st3d). A pure function
// of its arguments, so it is unit tested and fuzzed without a file
// (tests/fuzz/fuzz_layout.cpp); VideoReader::open() calls it.
#include <cstddef>
#include <cstdint>
#include <optional>

#include "platform/stereo_layout.h"

struct AVDictionary;

namespace sr {

// The layout named by a `stereo_layout` entry of `tags` (any letter case:
// Matroska stores tag names upper case), or none if absent or unknown.
std::optional<StereoLayout> layout_from_tag(const AVDictionary* tags);

// The layout of AV_PKT_DATA_STEREO3D side data (`size` bytes, no alignment
// required) for a packed frame of `frame` pixels, or none when the data is
// missing, short, or a packing we do not split (frame sequence,
// checkerboard, ...). stereo3d does not tell half from full: a 16:9 frame
// (aspect 1.70 to 1.80) is taken as half, as TVs do.
std::optional<StereoLayout> layout_from_stereo3d(const uint8_t* data, std::size_t size, Size frame);

// The signalled layout of a video stream: our tag wins (it tells half from
// full), the stream's before the container's, then the side data.
std::optional<StereoLayout> signalled_layout(const AVDictionary* stream_tags, const AVDictionary* container_tags,
                                             const uint8_t* stereo3d, std::size_t stereo3d_size, Size frame);

}  // namespace sr
