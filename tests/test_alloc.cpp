// The frame loop of the project's own code does not allocate (STYLE.md 1-2):
// first prove the counter fires, then count across 300 frames.
#include <gtest/gtest.h>

#include <cstdlib>
#include <random>

#include "platform/alloc_counter.h"
#include "runtime/retargeter.h"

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

INSTANTIATE_TEST_SUITE_P(Methods, RetargeterSteadyState,
                         ::testing::Values(Method::kLinear, Method::kCrop, Method::kLetterbox, Method::kFloating,
                                           Method::kFixed));

}  // namespace
}  // namespace sr
