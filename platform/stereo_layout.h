#pragma once
// How two eyes share one stored frame, and what each eye looks like on a
// display. Half layouts (sbs-half, tab-half) store anamorphic eyes: the eye is
// displayed at twice its stored width (or height). Retargeting works in
// display geometry (ALGORITHM.md, clarification 9).
#include <optional>
#include <string>
#include <string_view>

#include "platform/geometry.h"
#include "platform/image.h"
#include "platform/status.h"

namespace sr {

enum class StereoLayout { kMono, kSbs, kSbsHalf, kTab, kTabHalf };

// "mono", "sbs", "sbs-half", "tab", "tab-half".
std::optional<StereoLayout> parse_stereo_layout(std::string_view name);
const char* stereo_layout_name(StereoLayout layout);
inline bool is_side_by_side(StereoLayout l) { return l == StereoLayout::kSbs || l == StereoLayout::kSbsHalf; }
inline bool is_top_bottom(StereoLayout l) { return l == StereoLayout::kTab || l == StereoLayout::kTabHalf; }
inline bool is_half(StereoLayout l) { return l == StereoLayout::kSbsHalf || l == StereoLayout::kTabHalf; }
inline int eye_count(StereoLayout l) { return l == StereoLayout::kMono ? 1 : 2; }

// Geometry of one eye inside a packed frame.
struct EyeGeometry {
  Size stored;   // pixels of the eye in the packed frame
  Size display;  // the eye as shown (stored, with half layouts stretched back)
};

// The eye of a packed frame of `packed` size in `layout`. Fails when the
// layout does not fit: an odd packed width for sbs, an odd height for tab, or
// an eye whose stored size is odd along the split axis (4:2:0 chroma could not
// be split exactly), or an eye smaller than 32 pixels on either axis.
Status eye_geometry(StereoLayout layout, Size packed, EyeGeometry* out);

// The packed frame size that holds two eyes of display size `eye_display`
// in `layout` (for mono: the eye itself).
Size packed_size(StereoLayout layout, Size eye_display);
// Stored size of an eye of display size `eye_display` in `layout`.
Size stored_eye_size(StereoLayout layout, Size eye_display);

// Where eye `eye` (0 = left, 1 = right) sits in a packed frame.
ImageRect eye_rect(StereoLayout layout, Size packed, int eye);

// Splits a packed frame into its eyes (mono: left only). The eye images must
// be allocated at the stored eye size. Bit exact.
void unpack_eyes(const Image420& packed, StereoLayout layout, Image420& left, Image420& right);
// The inverse of unpack_eyes. Bit exact.
void pack_eyes(const Image420& left, const Image420& right, StereoLayout layout, Image420& packed);

}  // namespace sr
