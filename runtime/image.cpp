#include "runtime/image.h"

#include <algorithm>
#include <cstdint>

namespace sr {

std::size_t Image420::storage_bytes_for(int width, int height) {
  std::size_t total = 0;
  for (int p = 0; p < kPlanes; ++p)
    total += static_cast<std::size_t>((plane_width(width, p) + kAlign - 1) / kAlign * kAlign) * plane_height(height, p);
  return total + kAlign;
}

void Image420::allocate(int width, int height) {
  if (width != width_ || height != height_ || storage_.empty()) {
    width_ = width;
    height_ = height;
    std::size_t total = 0;
    std::size_t offsets[kPlanes];
    for (int p = 0; p < kPlanes; ++p) {
      stride_[p] = (plane_width(p) + kAlign - 1) / kAlign * kAlign;
      offsets[p] = total;
      total += static_cast<std::size_t>(stride_[p]) * plane_height(p);
    }
    storage_.assign(total + kAlign, 0);
    const auto base = reinterpret_cast<std::uintptr_t>(storage_.data());
    const std::size_t pad = (kAlign - base % kAlign) % kAlign;
    for (int p = 0; p < kPlanes; ++p) data_[p] = storage_.data() + pad + offsets[p];
  }
  fill();
}

void Image420::fill(uint8_t y, uint8_t u, uint8_t v) {
  const uint8_t values[kPlanes] = {y, u, v};
  for (int p = 0; p < kPlanes; ++p)
    for (int r = 0; r < plane_height(p); ++r) std::memset(row(p, r), values[p], plane_width(p));
}

bool Image420::same_pixels(const Image420& other) const {
  if (width_ != other.width_ || height_ != other.height_) return false;
  for (int p = 0; p < kPlanes; ++p)
    for (int r = 0; r < plane_height(p); ++r)
      if (std::memcmp(row(p, r), other.row(p, r), plane_width(p)) != 0) return false;
  return true;
}

void copy_rect(const Image420& src, const ImageRect& rect, Image420& dst) {
  for (int p = 0; p < Image420::kPlanes; ++p) {
    const int shift = p == 0 ? 0 : 1;
    const int x0 = rect.x >> shift, y0 = rect.y >> shift;
    const int w = Image420::plane_width(rect.width, p) , h = Image420::plane_height(rect.height, p);
    for (int r = 0; r < h; ++r) std::memcpy(dst.row(p, r), src.row(p, y0 + r) + x0, w);
  }
}

void paste(const Image420& src, Image420& dst, int x, int y) {
  for (int p = 0; p < Image420::kPlanes; ++p) {
    const int shift = p == 0 ? 0 : 1;
    const int x0 = x >> shift, y0 = y >> shift;
    for (int r = 0; r < src.plane_height(p); ++r)
      std::memcpy(dst.row(p, y0 + r) + x0, src.row(p, r), src.plane_width(p));
  }
}

}  // namespace sr
