// The cascade detector (runtime/analysis/cascade.h): the loader on hand-written
// cascades and on OpenCV's own (Debian's opencv-data), its errors, the exact
// response of a crafted window, the fast classifier against the plain one
// (as checkasm does), no allocation in detect(), and real detections.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "platform/alloc_counter.h"
#include "runtime/analysis/cascade.h"
#include "tests/test_support.h"

namespace sr::analysis {
namespace {

std::string data_path(const std::string& file) { return std::string(kOpenCvCascadeDir) + "/" + file; }

// A HAAR cascade of an 8x8 window and one feature, -1 x (1,1,3,6) + 2 x
// (4,1,3,6), in three stages: two stumps, one stump, one tree of two nodes.
const char* kHandHaar = R"(<?xml version="1.0"?>
<opencv_storage>
<cascade type_id="opencv-cascade-classifier">
  <stageType>BOOST</stageType>
  <featureType>HAAR</featureType>
  <height>8</height>
  <width>8</width>
  <stageParams>
    <maxWeakCount>2</maxWeakCount></stageParams>
  <featureParams>
    <maxCatCount>0</maxCatCount></featureParams>
  <stageNum>3</stageNum>
  <stages>
    <!-- stage 0 -->
    <_>
      <maxWeakCount>2</maxWeakCount>
      <stageThreshold>0.5</stageThreshold>
      <weakClassifiers>
        <_>
          <internalNodes>
            0 -1 0 2.15</internalNodes>
          <leafValues>
            1.0 -1.0</leafValues></_>
        <_>
          <internalNodes>
            0 -1 0 2.0e+00</internalNodes>
          <leafValues>
            0. 2.5e-01</leafValues></_></weakClassifiers></_>
    <_>
      <maxWeakCount>1</maxWeakCount>
      <stageThreshold>0.</stageThreshold>
      <weakClassifiers>
        <_>
          <internalNodes>0 -1 0 3.</internalNodes>
          <leafValues>0.5 -0.5</leafValues></_></weakClassifiers></_>
    <_>
      <maxWeakCount>1</maxWeakCount>
      <stageThreshold>1.</stageThreshold>
      <weakClassifiers>
        <_>
          <internalNodes>
            1 0 0 2.05 -1 -2 0 2.5</internalNodes>
          <leafValues>
            0.75 1.5 0.5</leafValues></_></weakClassifiers></_></stages>
  <features>
    <_>
      <rects>
        <_>
          1 1 3 6 -1.</_>
        <_>
          4 1 3 6 2.</_></rects>
      <tilted>0</tilted></_></features></cascade>
</opencv_storage>
)";

// An LBP cascade of a 9x9 window: one feature of 3x3 blocks, one stump whose
// subset holds only code 170 (word 5, bit 10).
const char* kHandLbp = R"(<?xml version="1.0"?>
<opencv_storage>
<cascade>
  <stageType>BOOST</stageType>
  <featureType>LBP</featureType>
  <height>9</height>
  <width>9</width>
  <featureParams>
    <maxCatCount>256</maxCatCount>
    <featSize>1</featSize></featureParams>
  <stages>
    <_>
      <maxWeakCount>1</maxWeakCount>
      <stageThreshold>0.5</stageThreshold>
      <weakClassifiers>
        <_>
          <internalNodes>
            0 -1 0 0 0 0 0 0 1024 0 0</internalNodes>
          <leafValues>
            0.75 -0.5</leafValues></_></weakClassifiers></_></stages>
  <features>
    <_>
      <rect>
        0 0 3 3</rect></_></features></cascade>
</opencv_storage>
)";

// An 8x8 image: columns 0-3 at `left`, 4-7 at `right`.
std::vector<uint8_t> two_halves(int left, int right) {
  std::vector<uint8_t> img(64);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 8; ++x) img[y * 8 + x] = static_cast<uint8_t>(x < 4 ? left : right);
  return img;
}

TEST(CascadeLoader, HandWrittenHaarCascade) {
  Cascade c;
  const Status st = parse_cascade(kHandHaar, &c, "hand");
  ASSERT_TRUE(st.is_ok()) << st.message();
  EXPECT_EQ(c.type, CascadeFeatureType::kHaar);
  EXPECT_EQ(c.window_w, 8);
  EXPECT_EQ(c.window_h, 8);
  ASSERT_EQ(c.stages.size(), 3u);
  EXPECT_EQ(c.stages[0].tree_count, 2);
  EXPECT_EQ(c.stages[0].threshold, 0.5f - 1e-5f);  // OpenCV's THRESHOLD_EPS, in float
  EXPECT_EQ(c.stages[1].threshold, 0.0f - 1e-5f);
  ASSERT_EQ(c.trees.size(), 4u);
  EXPECT_EQ(c.trees[3].node_count, 2);
  EXPECT_EQ(c.max_tree_nodes, 2);
  ASSERT_EQ(c.nodes.size(), 5u);
  EXPECT_EQ(c.nodes[0].threshold, 2.15f);
  EXPECT_EQ(c.nodes[3].left, 1);
  EXPECT_EQ(c.nodes[3].right, 0);
  EXPECT_EQ(c.nodes[4].left, -1);
  EXPECT_EQ(c.nodes[4].right, -2);
  ASSERT_EQ(c.leaves.size(), 9u);
  EXPECT_EQ(c.leaves[8], 0.5f);
  ASSERT_EQ(c.haar.size(), 1u);
  EXPECT_EQ(c.haar[0].rect_count, 2);
  EXPECT_EQ(c.haar[0].rect[1].x, 4);
  EXPECT_EQ(c.haar[0].weight[1], 2.0f);
  EXPECT_FALSE(c.has_tilted);
}

// The window's response by hand. The variance is taken over (1,1)-(6,6): 18
// pixels at L and 18 at R, so area * stddev = sqrt(36 * 18 (L^2 + R^2) -
// (18 (L + R))^2) = 18 |R - L|; the feature is -18 L + 2 * 18 R, so its
// normalised value is (2R - L) / |R - L|. OpenCV rejects windows whose
// standard deviation |R - L| / 2 is <= 10 before stage 0 (code -1).
TEST(CascadeLoader, HandWrittenHaarResponse) {
  Cascade c;
  ASSERT_TRUE(parse_cascade(kHandHaar, &c, "hand").is_ok());
  CascadeDetector det;
  ASSERT_TRUE(det.open(c, 8, 8, CascadeSettings{}).is_ok());
  struct Case {
    int left, right, code;
    double sum;
  } cases[] = {
      // 2.1: stage 0 = 1.0 + 0.25; stage 1 = 0.5; stage 2: 2.1 >= 2.05, leaf 0 = 0.75 < 1.
      {10, 110, -2, 0.75},
      // 2.2 >= 2.15: stage 0 = -1.0 + 0.25 < 0.5, rejected at stage 0.
      {10, 60, 0, -0.75},
      // -0.9: stage 0 = 1.0 + 0; stage 1 = 0.5; stage 2: < 2.05, then < 2.5, leaf 1 = 1.5.
      {110, 10, 1, 1.5},
      // 6.0 (deviation 12.5): stage 0 = -1.0 + 0.25.
      {100, 125, 0, -0.75},
      // Deviation 7.5, and a flat window: too flat to normalise.
      {100, 115, -1, 0.0},
      {100, 100, -1, 0.0},
  };
  for (const Case& k : cases) {
    const std::vector<uint8_t> img = two_halves(k.left, k.right);
    ASSERT_EQ(det.plan_levels(8, 8), 1);
    ASSERT_TRUE(det.build_level(img.data(), 8, 8, 8, 0).is_ok());
    double sum = 99, ref_sum = 99;
    EXPECT_EQ(det.classify(0, 0, &sum), k.code) << "L " << k.left << " R " << k.right;
    EXPECT_EQ(sum, k.sum) << "L " << k.left << " R " << k.right;
    EXPECT_EQ(det.classify_reference(0, 0, &ref_sum), k.code);
    EXPECT_EQ(ref_sum, k.sum);
    // One window, one scale: detect() finds it exactly when it passes.
    CascadeSettings raw;
    raw.min_neighbors = 0;
    CascadeDetector d2;
    ASSERT_TRUE(d2.open(c, 8, 8, raw).is_ok());
    ASSERT_TRUE(d2.detect(img.data(), 8, 8, 8).is_ok());
    EXPECT_EQ(d2.windows(), 1);
    EXPECT_EQ(d2.raw_hit_count(), k.code == 1 ? 1 : 0);
  }
}

// Blocks of the 9x9 window: 3x3 pixels each.
std::vector<uint8_t> lbp_blocks(const int b[3][3]) {
  std::vector<uint8_t> img(81);
  for (int y = 0; y < 9; ++y)
    for (int x = 0; x < 9; ++x) img[y * 9 + x] = static_cast<uint8_t>(b[y / 3][x / 3]);
  return img;
}

TEST(CascadeLoader, HandWrittenLbpResponse) {
  Cascade c;
  const Status st = parse_cascade(kHandLbp, &c, "hand-lbp");
  ASSERT_TRUE(st.is_ok()) << st.message();
  EXPECT_EQ(c.type, CascadeFeatureType::kLbp);
  ASSERT_EQ(c.subsets.size(), 8u);
  EXPECT_EQ(c.subsets[5], 1024u);
  CascadeDetector det;
  ASSERT_TRUE(det.open(c, 9, 9, CascadeSettings{}).is_ok());
  // Ring blocks >= the centre (100) set bits clockwise from the top-left:
  // 200 (128), 50, 100 (32), 0, 150 (8), 99, 101 (2), 0 -> code 170, in the
  // subset: left leaf 0.75, the window passes.
  const int pass[3][3] = {{200, 50, 100}, {0, 100, 0}, {101, 99, 150}};
  // The top middle block at 100 sets bit 64 too: code 234, not in the subset.
  const int fail[3][3] = {{200, 100, 100}, {0, 100, 0}, {101, 99, 150}};
  for (int t = 0; t < 2; ++t) {
    const std::vector<uint8_t> img = lbp_blocks(t == 0 ? pass : fail);
    ASSERT_EQ(det.plan_levels(9, 9), 1);
    ASSERT_TRUE(det.build_level(img.data(), 9, 9, 9, 0).is_ok());
    double sum = 0, ref = 0;
    EXPECT_EQ(det.classify(0, 0, &sum), t == 0 ? 1 : 0);
    EXPECT_EQ(sum, t == 0 ? 0.75 : -0.5);
    EXPECT_EQ(det.classify_reference(0, 0, &ref), t == 0 ? 1 : 0);
    EXPECT_EQ(ref, sum);
  }
}

std::string replace_once(std::string s, const std::string& from, const std::string& to) {
  const size_t p = s.find(from);
  if (p == std::string::npos) ADD_FAILURE() << "no '" << from << "' in the cascade text";
  else s.replace(p, from.size(), to);
  return s;
}

TEST(CascadeLoader, MalformedInputIsAnErrorWithAReason) {
  const std::string good = kHandHaar;
  struct Case {
    std::string xml;
    StatusCode code;
    std::string says;
  } cases[] = {
      {"", StatusCode::kInvalidArgument, "no element"},
      {"<opencv_storage><cascade>", StatusCode::kInvalidArgument, "never closed"},
      {"<opencv_storage><cascade></opencv_storage>", StatusCode::kInvalidArgument, "closes <cascade>"},
      {"<opencv_storage><!-- open comment", StatusCode::kInvalidArgument, "unterminated comment"},
      {"<storage><cascade/></storage>", StatusCode::kInvalidArgument, "not <opencv_storage>"},
      {"<opencv_storage></opencv_storage>", StatusCode::kInvalidArgument, "empty"},
      {"<opencv_storage><cascade><width>3</width></cascade></opencv_storage>", StatusCode::kInvalidArgument,
       "no <stageType>"},
      {"<opencv_storage><x a=1></x></opencv_storage>", StatusCode::kInvalidArgument, "unquoted"},
      {"junk<opencv_storage></opencv_storage>", StatusCode::kInvalidArgument, "text outside"},
      {replace_once(good, "<width>8</width>", "<width>eight</width>"), StatusCode::kInvalidArgument,
       "not an integer"},
      {replace_once(good, "2.15", "2.1.5"), StatusCode::kInvalidArgument, "not a number"},
      {replace_once(good, "0 -1 0 3.", "0 -1 0"), StatusCode::kInvalidArgument, "not a multiple of 4"},
      {replace_once(good, "0.5 -0.5", "0.5"), StatusCode::kInvalidArgument, "leafValues"},
      {replace_once(good, "0 -1 0 3.", "0 -1 7 3."), StatusCode::kInvalidArgument, "feature index"},
      {replace_once(good, "1 0 0 2.05 -1 -2 0 2.5", "1 0 0 2.05 1 -2 0 2.5"), StatusCode::kInvalidArgument,
       "cycle"},
      {replace_once(good, "4 1 3 6 2.", "6 1 3 6 2."), StatusCode::kInvalidArgument, "outside the 8x8 window"},
      {replace_once(good, "<stageType>BOOST", "<stageType>GAB"), StatusCode::kUnsupported, "only BOOST"},
      {replace_once(good, "<featureType>HAAR", "<featureType>HOG"), StatusCode::kUnsupported, "HOG"},
      {replace_once(good, "<maxCatCount>0", "<maxCatCount>256"), StatusCode::kUnsupported, "maxCatCount"},
      {"<opencv_storage><haar type_id=\"opencv-haar-classifier\"><size>24 24</size><stages/></haar>"
       "</opencv_storage>",
       StatusCode::kUnsupported, "old-format"},
  };
  for (const Case& k : cases) {
    Cascade c;
    const Status st = parse_cascade(k.xml, &c, "bad.xml");
    EXPECT_FALSE(st.is_ok()) << k.xml;
    EXPECT_EQ(st.code(), k.code) << st.message();
    EXPECT_NE(st.message().find(k.says), std::string::npos) << "'" << st.message() << "' does not say '" << k.says << "'";
    EXPECT_NE(st.message().find("bad.xml"), std::string::npos) << st.message();
  }
}

TEST(CascadeLoader, MissingFileIsAnIoErrorThatNamesThePackage) {
  Cascade c;
  const Status st = load_cascade("/nonexistent/opencv4/haarcascades/haarcascade_frontalface_default.xml", &c);
  EXPECT_EQ(st.code(), StatusCode::kIoError);
  EXPECT_NE(st.message().find("opencv-data"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("haarcascade_frontalface_default.xml"), std::string::npos) << st.message();
}

struct RealCascade {
  const char* file;
  CascadeFeatureType type;
  int w, h, stages;
  bool tilted;
  int max_tree_nodes;
};

const RealCascade kRealCascades[] = {
    {"haarcascades/haarcascade_frontalface_default.xml", CascadeFeatureType::kHaar, 24, 24, 25, false, 1},
    {"haarcascades/haarcascade_frontalface_alt.xml", CascadeFeatureType::kHaar, 20, 20, 22, false, 1},
    {"haarcascades/haarcascade_frontalface_alt2.xml", CascadeFeatureType::kHaar, 20, 20, 20, false, 2},
    {"haarcascades/haarcascade_profileface.xml", CascadeFeatureType::kHaar, 20, 20, 26, false, 1},
    {"haarcascades/haarcascade_upperbody.xml", CascadeFeatureType::kHaar, 22, 18, 30, true, 1},
    {"haarcascades/haarcascade_fullbody.xml", CascadeFeatureType::kHaar, 14, 28, 30, true, 1},
    {"lbpcascades/lbpcascade_frontalface_improved.xml", CascadeFeatureType::kLbp, 45, 45, 19, false, 1},
    {"lbpcascades/lbpcascade_frontalface.xml", CascadeFeatureType::kLbp, 24, 24, 20, false, 1},
    {"lbpcascades/lbpcascade_profileface.xml", CascadeFeatureType::kLbp, 20, 34, 16, false, 1},
};

class CascadeReal : public ::testing::TestWithParam<RealCascade> {};

TEST_P(CascadeReal, Loads) {
  const RealCascade& r = GetParam();
  const std::string path = data_path(r.file);
  if (!test::file_exists(path)) GTEST_SKIP() << path << " absent (Debian package opencv-data)";
  Cascade c;
  const Status st = load_cascade(path, &c);
  ASSERT_TRUE(st.is_ok()) << st.message();
  EXPECT_EQ(c.type, r.type);
  EXPECT_EQ(c.window_w, r.w);
  EXPECT_EQ(c.window_h, r.h);
  EXPECT_EQ(static_cast<int>(c.stages.size()), r.stages);
  EXPECT_EQ(c.has_tilted, r.tilted);
  EXPECT_EQ(c.max_tree_nodes, r.max_tree_nodes);
  CascadeDetector det;
  EXPECT_TRUE(det.open(c, 320, 180, CascadeSettings{}).is_ok());
}

INSTANTIATE_TEST_SUITE_P(OpenCvData, CascadeReal, ::testing::ValuesIn(kRealCascades),
                         [](const ::testing::TestParamInfo<RealCascade>& info) {
                           std::string n = info.param.file;
                           n = n.substr(n.find('/') + 1);
                           n = n.substr(0, n.find('.'));
                           return n;
                         });

// Every file opencv-data ships loads, except old-format ones, which are refused
// as kUnsupported.
TEST(CascadeLoader, EveryShippedFileLoadsOrIsOldFormat) {
  const char* files[] = {
      "haarcascade_eye.xml", "haarcascade_eye_tree_eyeglasses.xml", "haarcascade_frontalcatface.xml",
      "haarcascade_frontalcatface_extended.xml", "haarcascade_frontalface_alt_tree.xml",
      "haarcascade_lefteye_2splits.xml", "haarcascade_licence_plate_rus_16stages.xml", "haarcascade_lowerbody.xml",
      "haarcascade_righteye_2splits.xml", "haarcascade_russian_plate_number.xml", "haarcascade_smile.xml"};
  int seen = 0;
  for (const char* f : files) {
    const std::string path = data_path(std::string("haarcascades/") + f);
    if (!test::file_exists(path)) continue;
    ++seen;
    Cascade c;
    const Status st = load_cascade(path, &c);
    if (std::string(f) == "haarcascade_licence_plate_rus_16stages.xml") {
      EXPECT_EQ(st.code(), StatusCode::kUnsupported) << st.message();
      EXPECT_NE(st.message().find("old-format"), std::string::npos) << st.message();
    } else {
      EXPECT_TRUE(st.is_ok()) << f << ": " << st.message();
    }
  }
  if (seen == 0) GTEST_SKIP() << kOpenCvCascadeDir << " absent (Debian package opencv-data)";
}

// Piecewise-flat rectangles with noise and gradients: windows of every
// contrast, so cascades run deep enough to use many features.
std::vector<uint8_t> structured_random(std::mt19937& rng, int w, int h) {
  std::vector<uint8_t> img(static_cast<size_t>(w) * h);
  std::uniform_int_distribution<int> u8(0, 255), noise(-12, 12);
  const int base = u8(rng);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) img[y * w + x] = static_cast<uint8_t>((base + x + y) & 255);
  for (int k = 0; k < 30; ++k) {
    std::uniform_int_distribution<int> xs(0, w - 1), ys(0, h - 1);
    const int x0 = xs(rng), y0 = ys(rng), x1 = std::min(w, x0 + 2 + xs(rng) / 3), y1 = std::min(h, y0 + 2 + ys(rng) / 3);
    const int v = u8(rng);
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x) img[y * w + x] = static_cast<uint8_t>(v);
  }
  for (auto& p : img) p = static_cast<uint8_t>(std::clamp(p + noise(rng), 0, 255));
  return img;
}

// Every window of every level, fast against plain: same code, same stage sum
// (bit for bit). `all_pass` sets every stage threshold to -inf so each window
// runs every tree of every stage (every feature, tilted ones included).
void compare_fast_and_reference(const std::string& file, bool all_pass, int w, int h, uint32_t seed) {
  const std::string path = data_path(file);
  if (!test::file_exists(path)) GTEST_SKIP() << path << " absent (Debian package opencv-data)";
  Cascade c;
  ASSERT_TRUE(load_cascade(path, &c).is_ok());
  if (all_pass)
    for (CascadeStage& s : c.stages) s.threshold = -1e30f;
  CascadeDetector det;
  CascadeSettings settings;
  settings.scale_factor = 1.25;
  ASSERT_TRUE(det.open(c, w, h, settings).is_ok());
  std::mt19937 rng(seed);
  const std::vector<uint8_t> img = structured_random(rng, w, h);
  const int levels = det.plan_levels(w, h);
  ASSERT_GT(levels, 0);
  int64_t windows = 0, deep = 0;
  for (int k = 0; k < levels; ++k) {
    ASSERT_TRUE(det.build_level(img.data(), w, h, w, k).is_ok());
    const int step = all_pass ? 2 : 1;
    for (int y = 0; y + c.window_h <= det.level_height(); y += step)
      for (int x = 0; x + c.window_w <= det.level_width(); x += step) {
        double fast_sum = 0, ref_sum = 0;
        const int fast = det.classify(x, y, &fast_sum);
        const int ref = det.classify_reference(x, y, &ref_sum);
        ASSERT_EQ(fast, ref) << file << " level " << k << " window " << x << "," << y;
        ASSERT_EQ(fast_sum, ref_sum) << file << " level " << k << " window " << x << "," << y;
        ++windows;
        if (fast == 1 || fast < -1) ++deep;
      }
  }
  EXPECT_GT(windows, 100);
  if (all_pass) {
    EXPECT_GT(deep, windows / 2) << "most windows should pass every stage";
  }
  // The whole search: the same raw hits in the same order.
  CascadeSettings raw = settings;
  raw.min_neighbors = 0;
  CascadeDetector a, b;
  ASSERT_TRUE(a.open(c, w, h, raw).is_ok());
  ASSERT_TRUE(b.open(c, w, h, raw).is_ok());
  ASSERT_TRUE(a.detect(img.data(), w, h, w).is_ok());
  ASSERT_TRUE(b.detect_reference(img.data(), w, h, w).is_ok());
  EXPECT_EQ(a.windows(), b.windows());
  ASSERT_EQ(a.raw_hit_count(), b.raw_hit_count());
  for (int i = 0; i < a.raw_hit_count(); ++i) {
    EXPECT_EQ(a.raw_hits()[i].x, b.raw_hits()[i].x);
    EXPECT_EQ(a.raw_hits()[i].y, b.raw_hits()[i].y);
    EXPECT_EQ(a.raw_hits()[i].w, b.raw_hits()[i].w);
  }
  if (all_pass) {
    EXPECT_GT(a.raw_hit_count(), 0);
  }
}

TEST(CascadeFastVsReference, HaarStumps) {
  compare_fast_and_reference("haarcascades/haarcascade_frontalface_default.xml", false, 96, 72, 1);
}
TEST(CascadeFastVsReference, HaarStumpsEveryFeature) {
  compare_fast_and_reference("haarcascades/haarcascade_frontalface_default.xml", true, 56, 48, 2);
}
TEST(CascadeFastVsReference, HaarTreesEveryFeature) {
  compare_fast_and_reference("haarcascades/haarcascade_frontalface_alt2.xml", true, 52, 44, 3);
}
TEST(CascadeFastVsReference, HaarTiltedEveryFeature) {
  compare_fast_and_reference("haarcascades/haarcascade_upperbody.xml", true, 56, 44, 4);
}
TEST(CascadeFastVsReference, HaarTilted) {
  compare_fast_and_reference("haarcascades/haarcascade_upperbody.xml", false, 96, 72, 5);
}
TEST(CascadeFastVsReference, LbpEveryFeature) {
  compare_fast_and_reference("lbpcascades/lbpcascade_frontalface_improved.xml", true, 80, 72, 6);
}
TEST(CascadeFastVsReference, LbpProfile) {
  compare_fast_and_reference("lbpcascades/lbpcascade_profileface.xml", false, 96, 72, 7);
}

TEST(CascadeDetector, RejectsBadSettingsAndFrames) {
  Cascade c;
  ASSERT_TRUE(parse_cascade(kHandHaar, &c, "hand").is_ok());
  CascadeDetector det;
  CascadeSettings s;
  s.scale_factor = 1.0;
  EXPECT_EQ(det.open(c, 64, 64, s).code(), StatusCode::kInvalidArgument);
  s = CascadeSettings{};
  s.max_raw_hits = 0;
  EXPECT_EQ(det.open(c, 64, 64, s).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(det.open(Cascade{}, 64, 64, CascadeSettings{}).code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(det.open(c, 64, 64, CascadeSettings{}).is_ok());
  std::vector<uint8_t> img(128 * 128, 7);
  EXPECT_EQ(det.detect(img.data(), 128, 64, 128).code(), StatusCode::kInvalidArgument);  // wider than opened
  EXPECT_EQ(det.detect(img.data(), 64, 64, 32).code(), StatusCode::kInvalidArgument);    // stride < width
  EXPECT_TRUE(det.detect(img.data(), 4, 4, 4).is_ok());  // smaller than the window: nothing to search
  EXPECT_EQ(det.detection_count(), 0);
}

// A full hit array stops storing and counts the rest, as a pool says "full".
TEST(CascadeDetector, FullHitArrayCountsTheOverflow) {
  Cascade c;
  ASSERT_TRUE(parse_cascade(kHandHaar, &c, "hand").is_ok());
  for (CascadeStage& s : c.stages) s.threshold = -1e30f;  // every window is a hit
  CascadeSettings s;
  s.min_neighbors = 0;
  s.max_raw_hits = 5;
  CascadeDetector det;
  ASSERT_TRUE(det.open(c, 40, 30, s).is_ok());
  std::mt19937 rng(9);
  const std::vector<uint8_t> img = structured_random(rng, 40, 30);
  ASSERT_TRUE(det.detect(img.data(), 40, 30, 40).is_ok());
  EXPECT_EQ(det.raw_hit_count(), 5);
  EXPECT_GT(det.overflow(), 0);
  EXPECT_LE(det.raw_hit_count() + det.overflow(), det.windows());
}

TEST(CascadeDetector, DetectDoesNotAllocate) {
  if (!platform::alloc_counter_linked()) GTEST_SKIP() << "the allocation counter is not linked";
  ASSERT_TRUE(test::alloc_counter_fires());

  const std::string path = data_path("haarcascades/haarcascade_upperbody.xml");
  Cascade c;
  if (!load_cascade(path, &c).is_ok()) {
    ASSERT_TRUE(parse_cascade(kHandHaar, &c, "hand").is_ok());
  }
  CascadeDetector det;
  CascadeSettings s;
  s.min_neighbors = 1;
  ASSERT_TRUE(det.open(c, 160, 120, s).is_ok());
  std::mt19937 rng(11);
  const std::vector<uint8_t> a = structured_random(rng, 160, 120), b = structured_random(rng, 160, 120);
  platform::alloc_counter_arm();
  for (int i = 0; i < 4; ++i) {
    platform::ProjectScope scope;
    ASSERT_TRUE(det.detect((i % 2 ? a : b).data(), i < 2 ? 160 : 120, i < 2 ? 120 : 90, 160).is_ok());
  }
  platform::alloc_counter_disarm();
  EXPECT_EQ(platform::alloc_counter_count(), 0);
}

// Decodes the first (or the selected) frame of a picture or clip into gray
// bytes with ffmpeg.
bool decode_gray(const std::string& input, const std::string& filters, int w, int h, std::vector<uint8_t>* out) {
  const std::string raw = test::scratch_dir() + "/frame.gray";
  const test::CommandResult r = test::run("ffmpeg -v error -y -i '" + input + "' " + filters +
                                          " -frames:v 1 -f rawvideo -pix_fmt gray '" + raw + "'");
  if (r.exit_code != 0) return false;
  const std::string bytes = test::read_file(raw);
  if (bytes.size() != static_cast<size_t>(w) * h) return false;
  out->assign(bytes.begin(), bytes.end());
  return true;
}

double iou(const CascadeDetection& a, const CascadeDetection& b) {
  const int x0 = std::max(a.x, b.x), y0 = std::max(a.y, b.y);
  const int x1 = std::min(a.x + a.w, b.x + b.w), y1 = std::min(a.y + a.h, b.y + b.h);
  if (x1 <= x0 || y1 <= y0) return 0;
  const double i = static_cast<double>(x1 - x0) * (y1 - y0);
  return i / (static_cast<double>(a.w) * a.h + static_cast<double>(b.w) * b.h - i);
}

// Face photographs that Debian packages ship (none is installed by
// tools/install-deps.sh: both packages are large), with the face found by hand.
TEST(CascadeDetector, FindsTheFaceInAPhotograph) {
  const std::string face = data_path("haarcascades/haarcascade_frontalface_default.xml");
  if (!test::file_exists(face)) GTEST_SKIP() << face << " absent (Debian package opencv-data)";
  struct Photo {
    const char* path;  // package
    int w, h;
    CascadeDetection face;
  } photos[] = {
      {"/usr/lib/python3/dist-packages/skimage/data/astronaut.png", 512, 512, {180, 70, 90, 90, 0}},  // python3-skimage
      {"/usr/share/doc/opencv-doc/examples/data/messi5.jpg", 548, 342, {228, 95, 36, 36, 0}},         // opencv-doc
  };
  Cascade c;
  ASSERT_TRUE(load_cascade(face, &c).is_ok());
  int tried = 0;
  for (const Photo& p : photos) {
    if (!test::file_exists(p.path)) continue;
    ++tried;
    std::vector<uint8_t> img;
    ASSERT_TRUE(decode_gray(p.path, "", p.w, p.h, &img)) << p.path;
    CascadeDetector det;
    ASSERT_TRUE(det.open(c, p.w, p.h, CascadeSettings{}).is_ok());
    ASSERT_TRUE(det.detect(img.data(), p.w, p.h, p.w).is_ok());
    int matched = 0;
    for (int i = 0; i < det.detection_count(); ++i)
      if (iou(det.detections()[i], p.face) > 0.6) ++matched;
    EXPECT_EQ(matched, 1) << p.path << ": " << det.detection_count() << " detections";
  }
  if (tried == 0)
    GTEST_SKIP() << "no face photograph on this machine (python3-skimage's astronaut.png, opencv-doc's messi5.jpg)";
}

// A frame of the corridor clip (shared data, 1280x720): the detections OpenCV
// 4.6's CascadeClassifier::detectMultiScale(frame, objects, numDetections,
// 1.1, 3) returns for the same gray bytes, rectangle for rectangle and count
// for count (checked against Debian's libopencv-objdetect406). None of them is
// the rider's face, which is small and turned down: the cascades' misses and
// false alarms on such footage are OpenCV's too.
TEST(CascadeDetector, MatchesOpenCvOnACorridorFrame) {
  const std::string video = std::string(SR_SHARED_DATA_DIR) + "/sav048_corridor_scooter_L.mp4";
  if (!test::file_exists(video)) GTEST_SKIP() << video << " absent";
  std::vector<uint8_t> img;
  ASSERT_TRUE(decode_gray(video, "-vf 'select=eq(n\\,270)'", 1280, 720, &img));
  struct Expect {
    const char* file;
    std::vector<CascadeDetection> found;
  } expect[] = {
      {"haarcascades/haarcascade_frontalface_default.xml", {{476, 462, 54, 54, 4}}},
      {"haarcascades/haarcascade_frontalface_alt2.xml", {{253, 208, 89, 89, 5}}},
      {"haarcascades/haarcascade_profileface.xml", {}},
      {"haarcascades/haarcascade_upperbody.xml", {{472, 314, 109, 89, 4}}},
  };
  for (const Expect& e : expect) {
    const std::string path = data_path(e.file);
    if (!test::file_exists(path)) GTEST_SKIP() << path << " absent (Debian package opencv-data)";
    Cascade c;
    ASSERT_TRUE(load_cascade(path, &c).is_ok());
    CascadeDetector det;
    ASSERT_TRUE(det.open(c, 1280, 720, CascadeSettings{}).is_ok());
    ASSERT_TRUE(det.detect(img.data(), 1280, 720, 1280).is_ok());
    EXPECT_EQ(det.overflow(), 0);
    ASSERT_EQ(det.detection_count(), static_cast<int>(e.found.size())) << e.file;
    for (int i = 0; i < det.detection_count(); ++i) {
      const CascadeDetection& d = det.detections()[i];
      const CascadeDetection& x = e.found[i];
      EXPECT_TRUE(d.x == x.x && d.y == x.y && d.w == x.w && d.h == x.h && d.neighbors == x.neighbors)
          << e.file << ": " << d.x << "," << d.y << " " << d.w << "x" << d.h << " n=" << d.neighbors;
    }
  }
}

}  // namespace
}  // namespace sr::analysis
