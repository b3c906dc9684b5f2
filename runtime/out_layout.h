#pragma once
// How the retargeted eyes are packed into the output frame: the engine's
// choice (the Retargeter packs them), which the command line names.
#include <optional>
#include <string>

namespace sr {

// kSame: the input's packing. kLeft / kRight: one eye. kAnaglyph*: both eyes
// in one red-cyan picture for ordinary screens.
enum class OutLayout { kSame, kSbs, kSbsHalf, kTab, kTabHalf, kLeft, kRight, kAnaglyph, kAnaglyphDubois };
// "same", "sbs", "sbs-half", "tab", "tab-half", "left", "right", "anaglyph",
// "anaglyph-dubois".
std::optional<OutLayout> parse_out_layout(const std::string& name);
const char* out_layout_name(OutLayout layout);

}  // namespace sr
