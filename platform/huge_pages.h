#pragma once
// Memory for the large buffers that the stages size at open: pictures, and
// the analyser's and solver's per-pixel and per-node arrays.
//
// Why not plain new: in this VM a 4 kB page fault costs more than the
// kernel's zeroing of the page. Pictures first: a 2-frame 1080p run once
// spent 67% of its 1.8 s in open(), most of it in page faults under the
// zeroing of its ring. Then the arrays: the analyser's and solver's took
// sr_open 0.20 s of a 120-frame run's 1.8 s (0.11 s once they came from
// here). Buffers of 2 MB and more are aligned to 2 MB and advised as
// transparent huge pages (Linux MADV_HUGEPAGE; the system's THP mode here is
// "madvise"), whole huge pages only, so the tail keeps 4 kB pages and the RSS
// grows by nothing; every buffer of 64 kB and more is faulted in at once, in
// one call (MADV_POPULATE_WRITE, Linux 5.14). Still malloc-family
// (posix_memalign, calloc): sanitizers and the allocation-failure fuzzer see
// it, and a failure throws std::bad_alloc as a vector would.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <new>
#include <vector>

namespace sr {

// Uninitialised; 64-byte aligned (2 MB from 2 MB on); std::free() frees it.
uint8_t* allocate_huge_page_memory(std::size_t bytes);
// The same, zeroed, and aligned inside a larger block: std::free(*base)
// frees it.
uint8_t* allocate_zeroed_huge_page_memory(std::size_t bytes, void** base);

// A std::vector allocator for the stages' open-time arrays: small ones from
// operator new, those of 64 kB and more from allocate_huge_page_memory.
template <class T>
struct HugePageAllocator {
  using value_type = T;
  static constexpr std::size_t kMinBytes = std::size_t{64} << 10;
  HugePageAllocator() = default;
  template <class U>
  HugePageAllocator(const HugePageAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) {
    if (n > static_cast<std::size_t>(-1) / sizeof(T)) throw std::bad_array_new_length();
    if (n * sizeof(T) < kMinBytes) return std::allocator<T>().allocate(n);
    static_assert(alignof(T) <= 64, "allocate_huge_page_memory aligns to 64 bytes");
    return reinterpret_cast<T*>(allocate_huge_page_memory(n * sizeof(T)));
  }
  void deallocate(T* p, std::size_t n) noexcept {
    if (n * sizeof(T) < kMinBytes) std::allocator<T>().deallocate(p, n);
    else std::free(p);
  }
  template <class U>
  bool operator==(const HugePageAllocator<U>&) const noexcept { return true; }
  template <class U>
  bool operator!=(const HugePageAllocator<U>&) const noexcept { return false; }
};

template <class T>
using HugePageVector = std::vector<T, HugePageAllocator<T>>;

}  // namespace sr
