// Red-cyan anaglyph packing: expected colours from pure synthetic eyes, and
// Dubois' matrices keep grey grey.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "runtime/anaglyph.h"

namespace sr {
namespace {

struct Rgb8 {
  double r, g, b;  // 0..255
};

// Limited-range BT.709 YUV of an R'G'B' colour (0..1), the test's own
// conversion (independent of the one under test).
void fill_rgb(Image420& image, double r, double g, double b) {
  const double kr = 0.2126, kb = 0.0722, kg = 0.7152;
  const double y = kr * r + kg * g + kb * b;
  const auto code = [](double v) { return static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L)); };
  image.fill(code(16 + 219 * y), code(128 + 224 * (b - y) / (2 * (1 - kb))),
             code(128 + 224 * (r - y) / (2 * (1 - kr))));
}

Rgb8 rgb_at(const Image420& image, int x, int y) {
  const double kr = 0.2126, kb = 0.0722, kg = 0.7152;
  const double ly = (image.row(0, y)[x] - 16) / 219.0;
  const double cb = (image.row(1, y / 2)[x / 2] - 128) / 224.0, cr = (image.row(2, y / 2)[x / 2] - 128) / 224.0;
  const double r = ly + 2 * (1 - kr) * cr, b = ly + 2 * (1 - kb) * cb;
  const double g = (ly - kr * r - kb * b) / kg;
  return {255 * r, 255 * g, 255 * b};
}

void expect_rgb(const Image420& image, double r, double g, double b, double tolerance) {
  for (int y : {0, image.height() / 2, image.height() - 1})
    for (int x : {0, image.width() / 2, image.width() - 1}) {
      const Rgb8 c = rgb_at(image, x, y);
      EXPECT_NEAR(c.r, r, tolerance) << x << "," << y;
      EXPECT_NEAR(c.g, g, tolerance) << x << "," << y;
      EXPECT_NEAR(c.b, b, tolerance) << x << "," << y;
    }
}

// Tolerance for colours that went through YUV twice (8-bit codes, 4:2:0
// of a flat field): 3 of 255 per channel.
constexpr double kRoundTrip = 3.0;

TEST(Anaglyph, ColourTakesRedFromTheLeftAndCyanFromTheRight) {
  Image420 left, right, out;
  for (Image420* i : {&left, &right, &out}) i->allocate(64, 34);
  struct Case {
    double l[3], r[3], expected[3];
  };
  const Case cases[] = {
      {{1, 0, 0}, {0, 1, 1}, {255, 255, 255}},  // red left, cyan right: both filters pass: white
      {{0, 1, 1}, {1, 0, 0}, {0, 0, 0}},        // the other way round: each filter blocks: black
      {{1, 1, 1}, {0, 0, 0}, {255, 0, 0}},      // only the left eye lit: red
      {{0, 0, 0}, {1, 1, 1}, {0, 255, 255}},    // only the right eye lit: cyan
      {{0.5, 0.2, 0.9}, {0.1, 0.6, 0.3}, {127.5, 153, 76.5}},
  };
  for (const Case& c : cases) {
    fill_rgb(left, c.l[0], c.l[1], c.l[2]);
    fill_rgb(right, c.r[0], c.r[1], c.r[2]);
    ASSERT_TRUE(make_anaglyph(left, right, AnaglyphKind::kColour, YuvMatrix::kBt709, out).is_ok());
    expect_rgb(out, c.expected[0], c.expected[1], c.expected[2], kRoundTrip);
  }
}

TEST(Anaglyph, DuboisSendsEachEyeThroughItsFilter) {
  Image420 left, right, out;
  for (Image420* i : {&left, &right, &out}) i->allocate(48, 48);
  // Only the left eye lit (white): Dubois' left matrix gives linear
  // (1.05, -0.148, -0.115), clamped: pure red.
  fill_rgb(left, 1, 1, 1);
  fill_rgb(right, 0, 0, 0);
  ASSERT_TRUE(make_anaglyph(left, right, AnaglyphKind::kDubois, YuvMatrix::kBt709, out).is_ok());
  expect_rgb(out, 255, 0, 0, kRoundTrip);
  // Only the right eye lit: (-0.05, 1.147, 1.115), clamped: cyan.
  fill_rgb(left, 0, 0, 0);
  fill_rgb(right, 1, 1, 1);
  ASSERT_TRUE(make_anaglyph(left, right, AnaglyphKind::kDubois, YuvMatrix::kBt709, out).is_ok());
  expect_rgb(out, 0, 255, 255, kRoundTrip);
}

TEST(Anaglyph, DuboisOfGreyStaysNearGrey) {
  Image420 left, right, out;
  for (Image420* i : {&left, &right, &out}) i->allocate(33, 17);  // odd sizes: partial chroma blocks
  for (double level : {0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0}) {
    SCOPED_TRACE(level);
    fill_rgb(left, level, level, level);
    fill_rgb(right, level, level, level);
    ASSERT_TRUE(make_anaglyph(left, right, AnaglyphKind::kDubois, YuvMatrix::kBt709, out).is_ok());
    // The matrices' column sums are 1 to within 0.001 of linear light.
    expect_rgb(out, 255 * level, 255 * level, 255 * level, kRoundTrip);
    for (int k = 0; k < out.plane_height(1); ++k)
      for (int j = 0; j < out.plane_width(1); ++j) {
        ASSERT_NEAR(out.row(1, k)[j], 128, 1);
        ASSERT_NEAR(out.row(2, k)[j], 128, 1);
      }
  }
}

TEST(Anaglyph, Bt601AndMismatchedSizes) {
  Image420 left, right, out, small;
  for (Image420* i : {&left, &right, &out}) i->allocate(32, 32);
  small.allocate(16, 16);
  left.fill(100, 90, 160);
  right.fill(100, 90, 160);
  // The same picture in both eyes through the colour anaglyph is itself,
  // up to the YUV round trip, with either matrix.
  for (YuvMatrix m : {YuvMatrix::kBt601, YuvMatrix::kBt709}) {
    ASSERT_TRUE(make_anaglyph(left, right, AnaglyphKind::kColour, m, out).is_ok());
    EXPECT_NEAR(out.row(0, 5)[5], 100, 1);
    EXPECT_NEAR(out.row(1, 5)[5], 90, 1);
    EXPECT_NEAR(out.row(2, 5)[5], 160, 1);
  }
  EXPECT_EQ(make_anaglyph(left, small, AnaglyphKind::kColour, YuvMatrix::kBt709, out).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(make_anaglyph(left, right, AnaglyphKind::kDubois, YuvMatrix::kBt709, small).code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace sr
