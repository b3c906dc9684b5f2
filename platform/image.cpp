#include "platform/image.h"

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <new>

#include "platform/huge_pages.h"

namespace sr {

static_assert(Image420::kAlign <= 64, "allocate_huge_page_memory aligns to 64 bytes");

std::size_t Image420::storage_bytes_for(int width, int height) {
  std::size_t total = 0;
  for (int p = 0; p < kPlanes; ++p)
    total += static_cast<std::size_t>((plane_width(width, p) + kAlign - 1) / kAlign * kAlign) * plane_height(height, p);
  return total + kAlign;
}

void Image420::allocate(int width, int height) {
  allocate_unfilled(width, height);
  fill();
}

void Image420::allocate_unfilled(int width, int height) {
  if (width != width_ || height != height_ || !storage_) {
    int stride[kPlanes];
    std::size_t total = 0;
    std::size_t offsets[kPlanes];
    for (int p = 0; p < kPlanes; ++p) {
      stride[p] = (plane_width(width, p) + kAlign - 1) / kAlign * kAlign;
      offsets[p] = total;
      total += static_cast<std::size_t>(stride[p]) * plane_height(height, p);
    }
    // total + kAlign, as storage_bytes_for() accounts (the padding of the
    // unaligned storage this replaced; the start is aligned now). Allocated
    // before anything changes: on std::bad_alloc the image stays as it was.
    std::unique_ptr<uint8_t, FreeStorage> storage(allocate_huge_page_memory(total + kAlign));
    storage_ = std::move(storage);
    storage_size_ = total + kAlign;
    width_ = width;
    height_ = height;
    for (int p = 0; p < kPlanes; ++p) {
      stride_[p] = stride[p];
      data_[p] = storage_.get() + offsets[p];
    }
  }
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
