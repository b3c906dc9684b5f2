#pragma once
// Sizes in pixels: the value type every floor shares (an eye, a frame, a
// target). Which pixels (stored or display) is said where a Size is used.

namespace sr {

struct Size {
  int width = 0, height = 0;
  bool operator==(const Size&) const = default;
};

}  // namespace sr
