#include "runtime/out_layout.h"

namespace sr {

std::optional<OutLayout> parse_out_layout(const std::string& name) {
  if (name == "same") return OutLayout::kSame;
  if (name == "sbs") return OutLayout::kSbs;
  if (name == "sbs-half") return OutLayout::kSbsHalf;
  if (name == "tab") return OutLayout::kTab;
  if (name == "tab-half") return OutLayout::kTabHalf;
  if (name == "left") return OutLayout::kLeft;
  if (name == "right") return OutLayout::kRight;
  if (name == "anaglyph") return OutLayout::kAnaglyph;
  if (name == "anaglyph-dubois") return OutLayout::kAnaglyphDubois;
  return std::nullopt;
}

const char* out_layout_name(OutLayout layout) {
  switch (layout) {
    case OutLayout::kSame: return "same";
    case OutLayout::kSbs: return "sbs";
    case OutLayout::kSbsHalf: return "sbs-half";
    case OutLayout::kTab: return "tab";
    case OutLayout::kTabHalf: return "tab-half";
    case OutLayout::kLeft: return "left";
    case OutLayout::kRight: return "right";
    case OutLayout::kAnaglyph: return "anaglyph";
    case OutLayout::kAnaglyphDubois: return "anaglyph-dubois";
  }
  return "same";
}

}  // namespace sr
