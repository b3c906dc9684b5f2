#include "platform/stereo_layout.h"

namespace sr {

std::optional<StereoLayout> parse_stereo_layout(std::string_view name) {
  if (name == "mono") return StereoLayout::kMono;
  if (name == "sbs") return StereoLayout::kSbs;
  if (name == "sbs-half") return StereoLayout::kSbsHalf;
  if (name == "tab") return StereoLayout::kTab;
  if (name == "tab-half") return StereoLayout::kTabHalf;
  return std::nullopt;
}

const char* stereo_layout_name(StereoLayout layout) {
  switch (layout) {
    case StereoLayout::kMono: return "mono";
    case StereoLayout::kSbs: return "sbs";
    case StereoLayout::kSbsHalf: return "sbs-half";
    case StereoLayout::kTab: return "tab";
    case StereoLayout::kTabHalf: return "tab-half";
  }
  return "mono";
}

Status eye_geometry(StereoLayout layout, Size packed, EyeGeometry* out) {
  const std::string name = stereo_layout_name(layout);
  const std::string dims = std::to_string(packed.width) + "x" + std::to_string(packed.height);
  Size stored = packed;
  if (is_side_by_side(layout)) {
    if (packed.width % 2 != 0)
      return invalid_argument("layout " + name + " needs an even frame width, the input is " + dims);
    stored.width = packed.width / 2;
    if (stored.width % 2 != 0)
      return invalid_argument("layout " + name + " needs an even eye width (frame width divisible by 4), the input is " + dims);
  } else if (is_top_bottom(layout)) {
    if (packed.height % 2 != 0)
      return invalid_argument("layout " + name + " needs an even frame height, the input is " + dims);
    stored.height = packed.height / 2;
    if (stored.height % 2 != 0)
      return invalid_argument("layout " + name + " needs an even eye height (frame height divisible by 4), the input is " + dims);
  }
  if (stored.width < 32 || stored.height < 32)
    return invalid_argument("each eye must be at least 32x32 pixels; with layout " + name + " the input " + dims +
                            " gives " + std::to_string(stored.width) + "x" + std::to_string(stored.height));
  Size display = stored;
  if (layout == StereoLayout::kSbsHalf) display.width *= 2;
  if (layout == StereoLayout::kTabHalf) display.height *= 2;
  out->stored = stored;
  out->display = display;
  return Status::ok();
}

Size stored_eye_size(StereoLayout layout, Size eye_display) {
  Size s = eye_display;
  if (layout == StereoLayout::kSbsHalf) s.width = eye_display.width / 2;
  if (layout == StereoLayout::kTabHalf) s.height = eye_display.height / 2;
  return s;
}

Size packed_size(StereoLayout layout, Size eye_display) {
  Size s = stored_eye_size(layout, eye_display);
  if (is_side_by_side(layout)) s.width *= 2;
  if (is_top_bottom(layout)) s.height *= 2;
  return s;
}

ImageRect eye_rect(StereoLayout layout, Size packed, int eye) {
  ImageRect r{0, 0, packed.width, packed.height};
  if (is_side_by_side(layout)) {
    r.width = packed.width / 2;
    r.x = eye * r.width;
  } else if (is_top_bottom(layout)) {
    r.height = packed.height / 2;
    r.y = eye * r.height;
  }
  return r;
}

void unpack_eyes(const Image420& packed, StereoLayout layout, Image420& left, Image420& right) {
  const Size size{packed.width(), packed.height()};
  copy_rect(packed, eye_rect(layout, size, 0), left);
  if (layout != StereoLayout::kMono) copy_rect(packed, eye_rect(layout, size, 1), right);
}

void pack_eyes(const Image420& left, const Image420& right, StereoLayout layout, Image420& packed) {
  const Size size{packed.width(), packed.height()};
  const ImageRect l = eye_rect(layout, size, 0);
  paste(left, packed, l.x, l.y);
  if (layout != StereoLayout::kMono) {
    const ImageRect r = eye_rect(layout, size, 1);
    paste(right, packed, r.x, r.y);
  }
}

}  // namespace sr
