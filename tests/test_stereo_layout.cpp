#include <gtest/gtest.h>

#include "tests/test_support.h"

#include <random>

#include "platform/stereo_layout.h"

namespace sr {
namespace {

using test::fill_random;

class LayoutRoundTrip : public ::testing::TestWithParam<StereoLayout> {};

TEST_P(LayoutRoundTrip, PackThenUnpackIsBitExact) {
  const StereoLayout layout = GetParam();
  std::mt19937 rng(7);
  for (Size display : {Size{640, 360}, Size{96, 68}, Size{1920, 1080}}) {
    const Size stored = stored_eye_size(layout, display);
    const Size packed_sz = packed_size(layout, display);
    EyeGeometry geometry;
    ASSERT_TRUE(eye_geometry(layout, packed_sz, &geometry).is_ok());
    EXPECT_EQ(geometry.stored, stored);
    EXPECT_EQ(geometry.display, display);
    Image420 left, right, packed, left2, right2;
    left.allocate(stored.width, stored.height);
    right.allocate(stored.width, stored.height);
    fill_random(left, rng);
    fill_random(right, rng);
    packed.allocate(packed_sz.width, packed_sz.height);
    pack_eyes(left, right, layout, packed);
    left2.allocate(stored.width, stored.height);
    right2.allocate(stored.width, stored.height);
    unpack_eyes(packed, layout, left2, right2);
    EXPECT_TRUE(left.same_pixels(left2));
    if (layout != StereoLayout::kMono) {
      EXPECT_TRUE(right.same_pixels(right2));
      EXPECT_FALSE(left2.same_pixels(right2));
    }
  }
}

INSTANTIATE_TEST_SUITE_P(AllLayouts, LayoutRoundTrip,
                         ::testing::Values(StereoLayout::kMono, StereoLayout::kSbs, StereoLayout::kSbsHalf,
                                           StereoLayout::kTab, StereoLayout::kTabHalf));

// The picture type the layouts move around: a move takes the storage and
// leaves the source empty, and a view owns nothing.
TEST(Image420, MoveTakesTheStorageAndAViewOwnsNothing) {
  Image420 a;
  a.allocate(64, 34);
  a.fill(40, 50, 60);
  const std::size_t bytes = a.storage_bytes();
  EXPECT_EQ(bytes, Image420::storage_bytes_for(64, 34));
  EXPECT_EQ(reinterpret_cast<std::uintptr_t>(a.data(0)) % Image420::kAlign, 0u);
  Image420 b(std::move(a));
  EXPECT_EQ(b.storage_bytes(), bytes);
  EXPECT_EQ(b.width(), 64);
  EXPECT_EQ(b.row(2, 16)[31], 60);
  EXPECT_EQ(a.storage_bytes(), 0u);  // NOLINT(bugprone-use-after-move): the moved-from state is the test
  EXPECT_TRUE(a.empty());
  Image420 view;
  uint8_t* planes[Image420::kPlanes] = {b.data(0), b.data(1), b.data(2)};
  const int strides[Image420::kPlanes] = {b.stride(0), b.stride(1), b.stride(2)};
  view.wrap(64, 34, planes, strides);
  EXPECT_EQ(view.storage_bytes(), 0u);
  EXPECT_TRUE(view.same_pixels(b));
  a = std::move(b);
  EXPECT_EQ(a.storage_bytes(), bytes);
  EXPECT_EQ(b.storage_bytes(), 0u);  // NOLINT(bugprone-use-after-move)
  // An image that was a view allocates storage of its own again.
  view.allocate(64, 34);
  EXPECT_EQ(view.storage_bytes(), bytes);
  EXPECT_NE(view.data(0), a.data(0));
}

TEST(StereoLayout, SideBySidePlacesLeftEyeOnTheLeft) {
  Image420 left, right, packed;
  left.allocate(64, 48);
  right.allocate(64, 48);
  left.fill(50, 60, 70);
  right.fill(200, 210, 220);
  packed.allocate(128, 48);
  pack_eyes(left, right, StereoLayout::kSbs, packed);
  EXPECT_EQ(packed.row(0, 10)[63], 50);
  EXPECT_EQ(packed.row(0, 10)[64], 200);
  EXPECT_EQ(packed.row(1, 5)[31], 60);
  EXPECT_EQ(packed.row(2, 5)[32], 220);
}

TEST(StereoLayout, OddSizesThatDoNotSplitAreRejected) {
  EyeGeometry g;
  EXPECT_EQ(eye_geometry(StereoLayout::kSbs, Size{641, 360}, &g).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(eye_geometry(StereoLayout::kTab, Size{640, 361}, &g).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(eye_geometry(StereoLayout::kSbs, Size{62, 360}, &g).code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(eye_geometry(StereoLayout::kMono, Size{641, 361}, &g).is_ok());
  EXPECT_EQ(g.display, (Size{641, 361}));
  EXPECT_EQ(eye_geometry(StereoLayout::kMono, Size{31, 100}, &g).code(), StatusCode::kInvalidArgument);
}

TEST(StereoLayout, HalfLayoutsDoubleTheDisplayAxis) {
  EyeGeometry g;
  ASSERT_TRUE(eye_geometry(StereoLayout::kSbsHalf, Size{1920, 1080}, &g).is_ok());
  EXPECT_EQ(g.stored, (Size{960, 1080}));
  EXPECT_EQ(g.display, (Size{1920, 1080}));
  ASSERT_TRUE(eye_geometry(StereoLayout::kTabHalf, Size{1920, 1080}, &g).is_ok());
  EXPECT_EQ(g.stored, (Size{1920, 540}));
  EXPECT_EQ(g.display, (Size{1920, 1080}));
}

TEST(StereoLayout, NamesRoundTrip) {
  for (const char* n : {"mono", "sbs", "sbs-half", "tab", "tab-half"}) {
    auto l = parse_stereo_layout(n);
    ASSERT_TRUE(l.has_value());
    EXPECT_STREQ(stereo_layout_name(*l), n);
  }
  EXPECT_FALSE(parse_stereo_layout("sbs_half").has_value());
}

}  // namespace
}  // namespace sr
