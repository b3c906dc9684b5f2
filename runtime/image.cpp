#include "runtime/image.h"

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <new>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace sr {

namespace {

constexpr std::size_t kHugePage = std::size_t{2} << 20;

// Picture storage, uninitialised (allocate() fills it once, allocate_unfilled()
// leaves it to its first frame; a zeroing vector
// wrote every byte twice). Why not plain new: the pools are large (a 1080p
// sbs floating run holds ~260 MB of pictures, sized at open) and touching
// them page by page cost more than the rest of open(): in this VM a 4 kB
// page fault is expensive, and a 2-frame 1080p run spent 67% of its 1.8 s in
// open(), most of it in page faults under the zeroing. Buffers of 2 MB and
// more are aligned to 2 MB and advised as transparent huge pages (Linux
// MADV_HUGEPAGE; the system's THP mode here is "madvise"), whole huge pages
// only, so the tail keeps 4 kB pages and the RSS grows by nothing. Still
// malloc-family (posix_memalign): sanitizers and the allocation-failure
// fuzzer see it, and a failure throws std::bad_alloc as a vector would.
}  // namespace

namespace {
// Huge pages for the 2 MB-aligned `p`, faulted in now (whole huge pages
// only: the tail keeps 4 kB pages and the RSS grows by nothing).
void advise_huge_pages(void* p, std::size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  madvise(p, bytes / kHugePage * kHugePage, MADV_HUGEPAGE);  // advice only: failure changes nothing
#endif
#if defined(__linux__) && defined(MADV_POPULATE_WRITE)
  // Fault the pages in now, in one call (Linux 5.14): here each page-fault
  // exception costs more than the kernel's zeroing of the page, and every
  // page is written soon anyway (by the fill, or by the first frame a pool
  // slot takes). Same RSS; failure changes nothing.
  madvise(p, bytes / 4096 * 4096, MADV_POPULATE_WRITE);
#endif
}
}  // namespace

uint8_t* allocate_picture_memory(std::size_t bytes) {
  const bool huge = bytes >= kHugePage;
  void* p = nullptr;
  if (posix_memalign(&p, huge ? kHugePage : static_cast<std::size_t>(Image420::kAlign), bytes) != 0 || !p)
    throw std::bad_alloc();
  if (huge) advise_huge_pages(p, bytes);
  return static_cast<uint8_t*>(p);
}

uint8_t* allocate_zeroed_picture_memory(std::size_t bytes, void** base) {
  // calloc, not posix_memalign and memset: glibc's calloc does not clear
  // memory fresh from the kernel (mmap, or a new top of the heap), which is
  // zero already. A decoder's pool of 1080p sbs pictures is ~300 MB made
  // during the first frames, and its memset was 0.13 s of the decode
  // thread's time (the kernel's own zeroing of the pages, 0.25 s, stays).
  // The padding to a 2 MB boundary costs address space, not memory: the
  // pages before it are never touched.
  const bool huge = bytes >= kHugePage;
  const std::size_t align = huge ? kHugePage : static_cast<std::size_t>(Image420::kAlign);
  void* raw = std::calloc(1, bytes + align);
  if (!raw) throw std::bad_alloc();
  const std::uintptr_t start = (reinterpret_cast<std::uintptr_t>(raw) + align - 1) / align * align;
  uint8_t* p = reinterpret_cast<uint8_t*>(start);
  if (huge) advise_huge_pages(p, bytes);
  *base = raw;
  return p;
}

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
    std::unique_ptr<uint8_t, FreeStorage> storage(allocate_picture_memory(total + kAlign));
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
