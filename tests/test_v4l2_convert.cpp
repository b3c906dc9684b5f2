// The V4L2 output's kernels and its host-checkable errors (no device needed):
// 4:2:0 -> YUYV (reference on hand-computed bytes, fast against reference
// on random input, exact), 4:2:0 -> YU12 layout with padded rows, the
// frame sizes, format names, and the open() errors that need no driver. The
// real-driver tests are in test_v4l2.cpp (run inside the VM).
#include <gtest/gtest.h>

#include <cstdio>
#include <random>
#include <vector>

#include "io/v4l2_output.h"
#include "tests/test_support.h"

namespace sr {
namespace {

TEST(V4l2Convert, ReferenceYuyvIsExactWithChromaRepeatedForBothLinesOfAPair) {
  Image420 img;
  img.allocate(4, 4);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 4; ++x) img.row(0, y)[x] = static_cast<uint8_t>(10 * y + x);
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 2; ++x) {
      img.row(1, y)[x] = static_cast<uint8_t>(100 + 10 * y + x);
      img.row(2, y)[x] = static_cast<uint8_t>(200 + 10 * y + x);
    }
  const std::size_t bpl = 10;  // 8 bytes of pixels + 2 of padding
  std::vector<uint8_t> out(bpl * 4, 0xEE);
  yuv420_to_yuyv_reference(img, out.data(), bpl);
  const std::vector<uint8_t> expected = {
      0,  100, 1,  200, 2,  101, 3,  201, 0xEE, 0xEE,  // row 0: chroma row 0
      10, 100, 11, 200, 12, 101, 13, 201, 0xEE, 0xEE,  // row 1: chroma row 0 again
      20, 110, 21, 210, 22, 111, 23, 211, 0xEE, 0xEE,  // row 2: chroma row 1
      30, 110, 31, 210, 32, 111, 33, 211, 0xEE, 0xEE,
  };
  EXPECT_EQ(out, expected);
}

TEST(V4l2Convert, FastYuyvEqualsReferenceOnRandomInputEverySizeAndPadding) {
  std::mt19937 rng(7);
  int cases = 0;
  for (int width : {2, 4, 14, 16, 18, 30, 32, 34, 64, 66, 126, 640, 1922})
    for (int height : {1, 2, 3, 5, 8}) {
      for (std::size_t pad : {std::size_t{0}, std::size_t{6}, std::size_t{64}}) {
        Image420 img;
        img.allocate(width, height);
        test::fill_random(img, rng);
        const std::size_t bpl = 2 * static_cast<std::size_t>(width) + pad;
        std::vector<uint8_t> ref(bpl * height), fast(bpl * height);
        for (std::size_t i = 0; i < ref.size(); ++i) ref[i] = fast[i] = static_cast<uint8_t>(rng());
        yuv420_to_yuyv_reference(img, ref.data(), bpl);
        yuv420_to_yuyv(img, fast.data(), bpl);
        ASSERT_EQ(ref, fast) << width << "x" << height << " pad " << pad;
        ++cases;
      }
    }
  EXPECT_EQ(cases, 13 * 5 * 3);
}

TEST(V4l2Convert, Yu12IsPlanarWithHalfBytesPerLineChroma) {
  Image420 img;
  img.allocate(4, 2);
  std::mt19937 rng(3);
  test::fill_random(img, rng);
  const std::size_t bpl = 8;  // luma rows 8, chroma rows 4 (bytesperline / 2)
  const std::size_t bytes = V4l2Output::frame_bytes(V4l2PixelFormat::kYuv420, {4, 2}, bpl);
  ASSERT_EQ(bytes, 8u * 2 + 2 * 4 * 1);
  std::vector<uint8_t> out(bytes, 0xEE);
  yuv420_to_yu12(img, out.data(), bpl);
  std::vector<uint8_t> expected(bytes, 0xEE);
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 4; ++x) expected[y * bpl + x] = img.row(0, y)[x];
  for (int x = 0; x < 2; ++x) {
    expected[16 + x] = img.row(1, 0)[x];
    expected[20 + x] = img.row(2, 0)[x];
  }
  EXPECT_EQ(out, expected);
}

TEST(V4l2Convert, FrameBytesFollowBytesPerLine) {
  EXPECT_EQ(V4l2Output::frame_bytes(V4l2PixelFormat::kYuyv, {640, 480}, 1280), 640u * 480 * 2);
  EXPECT_EQ(V4l2Output::frame_bytes(V4l2PixelFormat::kYuyv, {640, 480}, 1344), 1344u * 480);
  EXPECT_EQ(V4l2Output::frame_bytes(V4l2PixelFormat::kYuv420, {640, 480}, 640), 640u * 480 * 3 / 2);
  EXPECT_EQ(V4l2Output::frame_bytes(V4l2PixelFormat::kYuv420, {1920, 1080}, 1920), 1920u * 1080 * 3 / 2);
}

TEST(V4l2Convert, ParseFormat) {
  EXPECT_EQ(V4l2Output::parse_format("yuyv"), V4l2PixelFormat::kYuyv);
  EXPECT_EQ(V4l2Output::parse_format("yuv420"), V4l2PixelFormat::kYuv420);
  EXPECT_EQ(V4l2Output::parse_format("yu12"), V4l2PixelFormat::kYuv420);
  EXPECT_EQ(V4l2Output::parse_format("YUYV"), std::nullopt);
  EXPECT_EQ(V4l2Output::parse_format("nv12"), std::nullopt);
  EXPECT_EQ(V4l2Output::parse_format(""), std::nullopt);
}

Status open_at(const std::string& device, Size size = {320, 240}) {
  V4l2Output out;
  V4l2Settings s;
  s.device = device;
  s.size = size;
  return out.open(s);
}

TEST(V4l2OutputHostErrors, MissingDevice) {
  const Status s = open_at("/dev/video77-does-not-exist");
  EXPECT_EQ(s.code(), StatusCode::kIoError);
  EXPECT_EQ(s.message(), "'/dev/video77-does-not-exist' does not exist");
}

TEST(V4l2OutputHostErrors, CharacterDeviceThatIsNotV4l2) {
  const Status s = open_at("/dev/null");
  EXPECT_EQ(s.code(), StatusCode::kIoError);
  EXPECT_EQ(s.message(), "'/dev/null' is not a V4L2 device");
}

TEST(V4l2OutputHostErrors, RegularFileIsNotACharacterDevice) {
  const std::string path = test::scratch_dir() + "/plain";
  test::write_text(path, "x");
  const Status s = open_at(path);
  EXPECT_EQ(s.code(), StatusCode::kIoError);
  EXPECT_EQ(s.message(), "'" + path + "' is not a character device (not a V4L2 device)");
}

TEST(V4l2OutputHostErrors, OddSizeIsRefusedBeforeTheDeviceIsTouched) {
  const Status s = open_at("/dev/video77-does-not-exist", {641, 360});
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "v4l2 output '/dev/video77-does-not-exist' needs an even width and height, got 641x360");
  EXPECT_EQ(open_at("/dev/null", {640, 361}).message(),
            "v4l2 output '/dev/null' needs an even width and height, got 640x361");
}

TEST(V4l2OutputHostErrors, WriteBeforeOpenIsAnError) {
  V4l2Output out;
  Image420 img;
  img.allocate(4, 4);
  const Status s = out.write_video(img, 0);
  EXPECT_EQ(s.code(), StatusCode::kInternal);
  EXPECT_EQ(out.pool_bytes(), 0u);
  EXPECT_TRUE(out.close().is_ok());
}

}  // namespace
}  // namespace sr
