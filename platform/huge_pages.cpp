#include "platform/huge_pages.h"

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace sr {

namespace {

constexpr std::size_t kHugePage = std::size_t{2} << 20;
constexpr std::size_t kPage = 4096;
constexpr std::size_t kAlign = 64;  // Image420::kAlign

// Huge pages for the 2 MB-aligned part of [p, p + bytes) (advice: failure
// changes nothing), then every whole page of it faulted in, in one call:
// every page is written soon anyway (by a fill, or by the first frame a pool
// slot takes). Same RSS; failure changes nothing.
void advise(void* p, std::size_t bytes) {
#if defined(__linux__)
  const std::uintptr_t start = reinterpret_cast<std::uintptr_t>(p);
#if defined(MADV_HUGEPAGE)
  const std::uintptr_t huge_begin = (start + kHugePage - 1) / kHugePage * kHugePage;
  const std::uintptr_t huge_end = (start + bytes) / kHugePage * kHugePage;
  if (huge_end > huge_begin) madvise(reinterpret_cast<void*>(huge_begin), huge_end - huge_begin, MADV_HUGEPAGE);
#endif
#if defined(MADV_POPULATE_WRITE)
  const std::uintptr_t page_begin = (start + kPage - 1) / kPage * kPage;
  const std::uintptr_t page_end = (start + bytes) / kPage * kPage;
  if (page_end > page_begin) madvise(reinterpret_cast<void*>(page_begin), page_end - page_begin, MADV_POPULATE_WRITE);
#endif
#else
  (void)p, (void)bytes;
#endif
}

std::size_t alignment_for(std::size_t bytes) { return bytes >= kHugePage ? kHugePage : kAlign; }

}  // namespace

uint8_t* allocate_huge_page_memory(std::size_t bytes) {
  void* p = nullptr;
  if (posix_memalign(&p, alignment_for(bytes), bytes) != 0 || !p) throw std::bad_alloc();
  if (bytes >= HugePageAllocator<uint8_t>::kMinBytes) advise(p, bytes);
  return static_cast<uint8_t*>(p);
}

uint8_t* allocate_zeroed_huge_page_memory(std::size_t bytes, void** base) {
  // calloc, not posix_memalign and memset: glibc's calloc does not clear
  // memory fresh from the kernel (mmap, or a new top of the heap), which is
  // zero already. A decoder's pool of 1080p sbs pictures is ~300 MB made
  // during the first frames, and its memset was 0.13 s of the decode
  // thread's time (the kernel's own zeroing of the pages, 0.25 s, stays).
  // Fresh memory's padding to the 2 MB boundary costs address space, not
  // memory: its pages are never touched.
  const std::size_t align = alignment_for(bytes);
  if (bytes > static_cast<std::size_t>(-1) - align) throw std::bad_alloc();
  void* raw = std::calloc(1, bytes + align);
  if (!raw) throw std::bad_alloc();
  const std::uintptr_t start = (reinterpret_cast<std::uintptr_t>(raw) + align - 1) / align * align;
  uint8_t* p = reinterpret_cast<uint8_t*>(start);
  if (bytes >= HugePageAllocator<uint8_t>::kMinBytes) advise(p, bytes);
  *base = raw;
  return p;
}

}  // namespace sr
