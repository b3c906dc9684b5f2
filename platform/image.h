#pragma once
// The internal picture: 8-bit planar YUV 4:2:0, limited range BT.601/709 as
// decoded. Chroma planes are ceil(w/2) x ceil(h/2), so odd sizes are exact.
// Storage is allocated once, by allocate(), at a stage's open(); the frame
// loop only writes into it.
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <utility>
#include <vector>

namespace sr {

struct ImageRect {
  int x = 0, y = 0, width = 0, height = 0;
};

class Image420 {
 public:
  Image420() = default;
  // Not copyable: the plane pointers point into this object's storage, and a
  // copy in the frame loop would be an allocation. Moves keep the buffer.
  Image420(const Image420&) = delete;
  Image420& operator=(const Image420&) = delete;
  // A move takes the storage; the source is left empty (no size, no planes,
  // storage_bytes() 0), as a moved-from vector was.
  Image420(Image420&& other) noexcept { *this = std::move(other); }
  Image420& operator=(Image420&& other) noexcept {
    if (this != &other) {
      storage_ = std::move(other.storage_);
      storage_size_ = std::exchange(other.storage_size_, 0);
      width_ = std::exchange(other.width_, 0);
      height_ = std::exchange(other.height_, 0);
      for (int p = 0; p < kPlanes; ++p) {
        stride_[p] = std::exchange(other.stride_[p], 0);
        data_[p] = std::exchange(other.data_[p], nullptr);
      }
    }
    return *this;
  }

  static constexpr int kPlanes = 3;
  // Rows start on 64-byte boundaries so vector kernels may load aligned.
  static constexpr int kAlign = 64;

  // Sizes the image; reallocates only when the size changes. Contents are
  // zeroed luma / neutral chroma (black).
  void allocate(int width, int height);
  // The same without the fill, for a pool slot that every use writes in full
  // before it reads it (the retargeter's ring of source frames): the fill
  // was a second pass over ~240 MB at a 1080p sbs open. The contents are
  // unspecified until written (fresh pages read as zero).
  void allocate_unfilled(int width, int height);
  // A view of planes someone else owns (a picture of the C interface):
  // nothing is allocated or copied, and the planes must outlive the view.
  // The view owns no storage (storage_bytes() is 0).
  void wrap(int width, int height, uint8_t* const data[kPlanes], const int stride[kPlanes]) {
    storage_.reset();
    storage_size_ = 0;
    width_ = width;
    height_ = height;
    for (int p = 0; p < kPlanes; ++p) {
      data_[p] = data[p];
      stride_[p] = stride[p];
    }
  }
  bool empty() const { return width_ == 0; }

  int width() const { return width_; }
  int height() const { return height_; }
  static int plane_width(int width, int plane) { return plane == 0 ? width : (width + 1) / 2; }
  static int plane_height(int height, int plane) { return plane == 0 ? height : (height + 1) / 2; }
  int plane_width(int plane) const { return plane_width(width_, plane); }
  int plane_height(int plane) const { return plane_height(height_, plane); }
  int stride(int plane) const { return stride_[plane]; }
  uint8_t* data(int plane) { return data_[plane]; }
  const uint8_t* data(int plane) const { return data_[plane]; }
  uint8_t* row(int plane, int y) { return data_[plane] + static_cast<std::ptrdiff_t>(y) * stride_[plane]; }
  const uint8_t* row(int plane, int y) const {
    return data_[plane] + static_cast<std::ptrdiff_t>(y) * stride_[plane];
  }
  // Fills with a YUV colour (default black, limited range).
  void fill(uint8_t y = 16, uint8_t u = 128, uint8_t v = 128);
  // True when both have the same size and the same visible pixels.
  bool same_pixels(const Image420& other) const;
  // Bytes held by the storage (for memory accounting at open).
  std::size_t storage_bytes() const { return storage_size_; }
  // What storage_bytes() would be after allocate(width, height).
  static std::size_t storage_bytes_for(int width, int height);

 private:
  int width_ = 0, height_ = 0;
  int stride_[kPlanes] = {0, 0, 0};
  uint8_t* data_[kPlanes] = {nullptr, nullptr, nullptr};
  struct FreeStorage {
    void operator()(uint8_t* p) const noexcept { std::free(p); }
  };
  // allocate_huge_page_memory() (platform/huge_pages.h), uninitialised: allocate()
  // fills it once, allocate_unfilled() leaves it to the first frame (a
  // zeroing vector wrote every byte twice).
  std::unique_ptr<uint8_t, FreeStorage> storage_;
  std::size_t storage_size_ = 0;
};

// Copies a rectangle of `src` (luma coordinates; x, y, width and height even
// unless they reach the image edge) to the top-left of `dst`, which must be at
// least that size. Chroma follows at half resolution.
void copy_rect(const Image420& src, const ImageRect& rect, Image420& dst);
// Copies all of `src` into `dst` at luma position (x, y), both even.
void paste(const Image420& src, Image420& dst, int x, int y);

}  // namespace sr
