// The frame loop of the project's own code does not allocate (STYLE.md 1-2):
// first prove the counter fires, then count across 300 frames.
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <vector>
#include <random>

#include "platform/alloc_counter.h"
#include "platform/huge_pages.h"
#include "runtime/retargeter.h"

#if defined(__linux__)
#include <sys/mman.h>
#include <unistd.h>
#endif

namespace sr {
namespace {

TEST(AllocCounter, FiresOnNewAndOnMallocInProjectScope) {
  ASSERT_TRUE(platform::alloc_counter_linked());
  platform::alloc_counter_arm();
  int* volatile p = new int(3);
  delete p;
  EXPECT_EQ(platform::alloc_counter_count(), 1);
  void* volatile outside = std::malloc(64);  // not project code: not counted
  std::free(outside);
  EXPECT_EQ(platform::alloc_counter_count(), 1);
  {
    platform::ProjectScope scope;
    void* volatile inside = std::malloc(64);
    std::free(inside);
  }
  platform::alloc_counter_disarm();
  if (platform::alloc_counter_counts_malloc()) {
    EXPECT_EQ(platform::alloc_counter_count(), 2);
  }
  int* volatile q = new int(4);  // disarmed: not counted
  delete q;
  EXPECT_LE(platform::alloc_counter_count(), 2);
}

class RetargeterSteadyState : public ::testing::TestWithParam<Method> {};

TEST_P(RetargeterSteadyState, ThreeHundredFramesWithoutAllocation) {
  RetargetSettings settings;
  settings.eyes = 2;
  settings.source_eye = EyeGeometry{{320, 180}, {640, 180}};  // a half-width eye
  settings.target_eye_display = {480, 180};
  settings.method = GetParam();
  settings.same_layout = StereoLayout::kSbsHalf;
  Retargeter retargeter;
  ASSERT_TRUE(retargeter.open(settings).is_ok());

  std::mt19937 rng(5);
  Image420 frames[2][2];
  for (auto& pair : frames)
    for (Image420& eye : pair) {
      eye.allocate(320, 180);
      for (int p = 0; p < Image420::kPlanes; ++p)
        for (int r = 0; r < eye.plane_height(p); ++r)
          for (int c = 0; c < eye.plane_width(p); ++c) eye.row(p, r)[c] = static_cast<uint8_t>(rng());
    }
  int64_t pulled = 0;
  auto step = [&](int64_t n) {
    platform::ProjectScope scope;
    Image420 *left = nullptr, *right = nullptr;
    ASSERT_TRUE(retargeter.input_slot(&left, &right).is_ok());
    copy_rect(frames[n % 2][0], ImageRect{0, 0, 320, 180}, *left);
    copy_rect(frames[n % 2][1], ImageRect{0, 0, 320, 180}, *right);
    ASSERT_TRUE(retargeter.commit_input(n).is_ok());
    const Image420* out = nullptr;
    int64_t pts = 0;
    while (retargeter.pull(&out, &pts).is_ok()) {
      if (pts != pulled) ADD_FAILURE() << "frame " << pts << " came out as " << pulled;
      ++pulled;
    }
  };
  // Warm-up: two solver windows, so every stage has run once.
  const int64_t warmup = 64, total = warmup + 300;
  for (int64_t n = 0; n < warmup; ++n) step(n);
  platform::alloc_counter_arm();
  for (int64_t n = warmup; n < total; ++n) step(n);
  platform::alloc_counter_disarm();
  EXPECT_EQ(platform::alloc_counter_count(), 0);
  ASSERT_TRUE(retargeter.flush().is_ok());
  const Image420* out = nullptr;
  int64_t pts = 0;
  while (retargeter.pull(&out, &pts).is_ok()) ++pulled;
  EXPECT_EQ(pulled, total);
}

#if defined(__linux__)
// How many of the pages of [p, p + bytes) are resident.
std::size_t resident_pages(const void* p, std::size_t bytes) {
  const std::size_t page = static_cast<std::size_t>(sysconf(_SC_PAGESIZE));
  const auto start = reinterpret_cast<std::uintptr_t>(p) / page * page;
  const std::size_t len = reinterpret_cast<std::uintptr_t>(p) + bytes - start;
  std::vector<unsigned char> in((len + page - 1) / page);
  if (mincore(reinterpret_cast<void*>(start), len, in.data()) != 0) return 0;
  std::size_t n = 0;
  for (unsigned char c : in) n += c & 1;
  return n;
}
#endif

// The open-time arrays: 2 MB-aligned from 2 MB on, 64-byte aligned from
// 64 kB on, and resident as soon as they are allocated (one madvise, not a
// page fault per 4 kB page), before anything writes them.
TEST(HugePages, LargeArraysAreAlignedAndFaultedInAtOnce) {
  HugePageVector<double> big(std::size_t{1} << 20, 1.5);  // 8 MB
  EXPECT_EQ(reinterpret_cast<std::uintptr_t>(big.data()) % (std::size_t{2} << 20), 0u);
  EXPECT_EQ(big[0], 1.5);
  EXPECT_EQ(big.back(), 1.5);
  HugePageVector<uint8_t> mid(std::size_t{100} << 10, 7);
  EXPECT_EQ(reinterpret_cast<std::uintptr_t>(mid.data()) % 64, 0u);
  HugePageVector<int32_t> small(10, 3);  // operator new's
  EXPECT_EQ(small[9], 3);
  big.assign(10, 0.0);  // reuses the block: same capacity
  EXPECT_EQ(big.capacity(), std::size_t{1} << 20);
#if defined(__linux__) && defined(MADV_POPULATE_WRITE)
  HugePageAllocator<double> allocator;
  const std::size_t n = std::size_t{3} << 20;  // 24 MB, not yet written
  double* raw = allocator.allocate(n);
  const std::size_t bytes = n * sizeof(double);
  const std::size_t pages = bytes / static_cast<std::size_t>(sysconf(_SC_PAGESIZE));
  EXPECT_EQ(resident_pages(raw, bytes), pages) << "populated at allocation";
  allocator.deallocate(raw, n);
#endif
}

// The decoder's pictures come zeroed (libav's own pool is, and the padding
// of the rows then holds the same bytes in every run), 2 MB-aligned inside
// their block, also when the block is memory used and freed before.
TEST(HugePages, ZeroedMemoryIsZeroAfterReuse) {
  const std::size_t bytes = (std::size_t{6} << 20) + 12345;
  for (int round = 0; round < 3; ++round) {
    void* base = nullptr;
    uint8_t* p = allocate_zeroed_huge_page_memory(bytes, &base);
    ASSERT_NE(p, nullptr);
    EXPECT_EQ(reinterpret_cast<std::uintptr_t>(p) % (std::size_t{2} << 20), 0u);
    EXPECT_GE(p, static_cast<uint8_t*>(base));
    EXPECT_LE(p - static_cast<uint8_t*>(base), std::ptrdiff_t{2} << 20);
    std::size_t nonzero = 0;
    for (std::size_t i = 0; i < bytes; ++i) nonzero += p[i] != 0;
    EXPECT_EQ(nonzero, 0u) << "round " << round;
    std::memset(p, 0xab, bytes);  // dirty, for the next round to reuse
    std::free(base);
    // A small block of the same heap, freed: glibc then serves the next
    // calloc from reused memory more often.
    void* volatile other = std::malloc(bytes / 2);
    std::memset(other, 0xcd, bytes / 2);
    std::free(other);
  }
}

INSTANTIATE_TEST_SUITE_P(Methods, RetargeterSteadyState,
                         ::testing::Values(Method::kLinear, Method::kCrop, Method::kLetterbox, Method::kFloating,
                                           Method::kFixed));

}  // namespace
}  // namespace sr
