// libFuzzer target: the stereo layout names, the eye geometry of any frame
// size (with an unpack/pack round trip on small frames), and what a stream's
// tags and AVStereo3D side data say about its layout (io/layout_signal.h,
// the logic of VideoReader::open). Every property below is one the pipeline
// relies on; a violation traps so libFuzzer reports it.
#include <fuzzer/FuzzedDataProvider.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

extern "C" {
#include <libavutil/dict.h>
#include <libavutil/stereo3d.h>
}

#include "io/layout_signal.h"
#include "platform/stereo_layout.h"

namespace {

// Frames up to this size get the pixel round trip (bounds the work per input).
constexpr int kMaxRoundTripSide = 160;
constexpr int kMaxTags = 4;
constexpr std::size_t kMaxTagText = 24;

void check(bool condition) {
  if (!condition) __builtin_trap();
}

bool inside(const sr::ImageRect& r, sr::Size frame) {
  return r.x >= 0 && r.y >= 0 && r.width >= 0 && r.height >= 0 && r.x + r.width <= frame.width &&
         r.y + r.height <= frame.height;
}

void check_geometry(sr::StereoLayout layout, sr::Size packed, bool round_trip) {
  sr::EyeGeometry eye;
  const sr::Status status = sr::eye_geometry(layout, packed, &eye);
  if (!status.is_ok()) {
    check(status.code() == sr::StatusCode::kInvalidArgument);
    check(!status.message().empty() && status.message().find('\n') == std::string::npos);
    return;
  }
  // eye_geometry's promise: eyes of at least 32x32, even along the split axis.
  check(eye.stored.width >= 32 && eye.stored.height >= 32);
  if (sr::is_side_by_side(layout)) check(eye.stored.width % 2 == 0 && eye.stored.width * 2 == packed.width);
  if (sr::is_top_bottom(layout)) check(eye.stored.height % 2 == 0 && eye.stored.height * 2 == packed.height);
  // The display size maps back to the same stored and packed sizes.
  check(sr::stored_eye_size(layout, eye.display) == eye.stored);
  check(sr::packed_size(layout, eye.display) == packed);
  for (int e = 0; e < sr::eye_count(layout); ++e) {
    const sr::ImageRect r = sr::eye_rect(layout, packed, e);
    check(inside(r, packed));
    check(r.width == eye.stored.width && r.height == eye.stored.height);
  }
  if (!round_trip) return;
  // unpack_eyes then pack_eyes gives back the same pixels, bit exact.
  sr::Image420 frame, left, right, repacked;
  frame.allocate(packed.width, packed.height);
  for (int p = 0; p < sr::Image420::kPlanes; ++p)
    for (int y = 0; y < frame.plane_height(p); ++y)
      for (int x = 0; x < frame.plane_width(p); ++x) frame.row(p, y)[x] = static_cast<uint8_t>(x * 7 + y * 13 + p);
  left.allocate(eye.stored.width, eye.stored.height);
  right.allocate(eye.stored.width, eye.stored.height);
  repacked.allocate(packed.width, packed.height);
  sr::unpack_eyes(frame, layout, left, right);
  sr::pack_eyes(left, right, layout, repacked);
  check(repacked.same_pixels(frame));
}

void add_tags(FuzzedDataProvider& fdp, AVDictionary** dict) {
  const int count = fdp.ConsumeIntegralInRange(0, kMaxTags);
  for (int i = 0; i < count; ++i) {
    const std::string key = fdp.ConsumeRandomLengthString(kMaxTagText);
    const std::string value = fdp.ConsumeRandomLengthString(kMaxTagText);
    if (!key.empty()) av_dict_set(dict, key.c_str(), value.c_str(), 0);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  FuzzedDataProvider fdp(data, size);
  const auto layout = static_cast<sr::StereoLayout>(fdp.ConsumeIntegralInRange(0, 4));

  // Names: what parses is a layout whose name is the text.
  const std::string name = fdp.ConsumeRandomLengthString(16);
  if (const auto parsed = sr::parse_stereo_layout(name)) check(sr::stereo_layout_name(*parsed) == name);
  check(sr::parse_stereo_layout(sr::stereo_layout_name(layout)) == layout);

  // Geometry: any int size, and small sizes with the pixel round trip.
  const sr::Size any{fdp.ConsumeIntegral<int>(), fdp.ConsumeIntegral<int>()};
  check_geometry(layout, any, false);
  const sr::Size small{fdp.ConsumeIntegralInRange(0, kMaxRoundTripSide), fdp.ConsumeIntegralInRange(0, kMaxRoundTripSide)};
  check_geometry(layout, small, true);

  // Side-data signalling, with tags in the stream and the container.
  const sr::Size frame = fdp.ConsumeBool() ? small : any;
  AVDictionary* stream_tags = nullptr;
  AVDictionary* container_tags = nullptr;
  add_tags(fdp, &stream_tags);
  add_tags(fdp, &container_tags);
  // The side data: the rest of the bytes, in a buffer of exactly that size
  // so that a read past it is an AddressSanitizer report.
  const std::vector<uint8_t> side = fdp.ConsumeRemainingBytes<uint8_t>();
  const uint8_t* side_data = side.empty() ? nullptr : side.data();
  const auto signalled = sr::signalled_layout(stream_tags, container_tags, side_data, side.size(), frame);
  const auto from_stream = sr::layout_from_tag(stream_tags);
  const auto from_container = sr::layout_from_tag(container_tags);
  const auto from_side = sr::layout_from_stereo3d(side_data, side.size(), frame);
  check(signalled == (from_stream ? from_stream : from_container ? from_container : from_side));
  if (from_side && *from_side != sr::StereoLayout::kMono) {
    check(side.size() >= sizeof(AVStereo3D));
    const double aspect = frame.height > 0 ? static_cast<double>(frame.width) / frame.height : 0.0;
    check(sr::is_half(*from_side) == (aspect >= 1.70 && aspect <= 1.80));
  }
  av_dict_free(&stream_tags);
  av_dict_free(&container_tags);
  return 0;
}
