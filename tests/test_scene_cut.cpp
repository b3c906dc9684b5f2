// Scene cuts against the synthetic truth: precision and recall >= 0.95.
#include <gtest/gtest.h>

#include <set>

#include "runtime/scene_cut.h"
#include "tools/sample/sample_generator.h"

namespace sr {
namespace {

struct Score {
  int true_positive = 0, false_positive = 0, false_negative = 0;
};

void score_clip(const sample::SampleSettings& settings, Score* score) {
  sample::SampleGenerator gen;
  ASSERT_TRUE(gen.open(settings).is_ok());
  const std::set<int> truth(gen.cuts().begin(), gen.cuts().end());
  SceneCutDetector detector;
  for (int t = 0; t < settings.frames; ++t) {
    ASSERT_TRUE(gen.render(t).is_ok());
    const bool cut = detector.push(gen.eye(0));
    const bool real = truth.count(t) > 0;
    if (cut && real) ++score->true_positive;
    if (cut && !real) ++score->false_positive;
    if (!cut && real) ++score->false_negative;
  }
}

TEST(SceneCut, PrecisionAndRecallOnSyntheticClips) {
  Score score;
  int clips = 0;
  // Seeds 101-116: the thresholds were chosen on seeds 1-8, these are held out.
  for (uint32_t seed = 101; seed <= 116; ++seed) {
    sample::SampleSettings s;
    s.eye_size = {320, 180};
    s.frames = 60;
    s.cuts = 1 + static_cast<int>(seed % 4);
    s.objects = static_cast<int>(seed % 5);
    s.pan_px_per_frame = (seed % 3) * 2.5 - 2.5;  // -2.5, 0, 2.5 px per frame
    s.seed = seed;
    score_clip(s, &score);
    ++clips;
  }
  const int detected = score.true_positive + score.false_positive;
  const int real = score.true_positive + score.false_negative;
  ASSERT_GT(real, 0);
  const double precision = detected ? static_cast<double>(score.true_positive) / detected : 0;
  const double recall = static_cast<double>(score.true_positive) / real;
  std::printf("scene cuts over %d clips: %d real, %d detected, precision %.3f, recall %.3f\n", clips, real, detected,
              precision, recall);
  EXPECT_GE(precision, 0.95);
  EXPECT_GE(recall, 0.95);
}

TEST(SceneCut, FastPanWithoutCutsNeverFires) {
  Score score;
  for (double pan : {-8.0, 4.0, 8.0}) {
    sample::SampleSettings s;
    s.eye_size = {640, 360};
    s.frames = 90;
    s.objects = 4;
    s.pan_px_per_frame = pan;
    s.seed = 11;
    score_clip(s, &score);
  }
  EXPECT_EQ(score.false_positive, 0);
}

TEST(SceneCut, FirstFrameIsNoCutAndResetForgets) {
  Image420 a, b;
  a.allocate(64, 48);
  b.allocate(64, 48);
  a.fill(30, 100, 100);
  b.fill(220, 160, 90);
  SceneCutDetector d;
  EXPECT_FALSE(d.push(a));
  EXPECT_TRUE(d.push(b));
  d.reset();
  EXPECT_FALSE(d.push(a));
}

}  // namespace
}  // namespace sr

namespace sr {
namespace {

// The fast signature (column sums per band, interleaved histograms) against
// the plain loops, on random pictures of odd and even sizes, and on flat
// ones (every sample in one histogram bin).
TEST(SceneCut, FastSignatureMatchesReference) {
  uint32_t state = 12345;
  auto next = [&] {
    state = state * 1664525u + 1013904223u;
    return static_cast<uint8_t>(state >> 24);
  };
  for (const auto& [w, h] : {std::pair{32, 32}, std::pair{33, 35}, std::pair{130, 67}, std::pair{641, 361},
                             std::pair{1920, 1080}}) {
    for (bool flat : {false, true}) {
      Image420 img;
      img.allocate(w, h);
      for (int p = 0; p < Image420::kPlanes; ++p)
        for (int y = 0; y < img.plane_height(p); ++y)
          for (int x = 0; x < img.plane_width(p); ++x) img.row(p, y)[x] = flat ? 200 : next();
      SceneCutDetector::Signature fast, ref;
      SceneCutDetector::compute(img, &fast);
      SceneCutDetector::compute_reference(img, &ref);
      EXPECT_EQ(fast.thumb, ref.thumb) << w << "x" << h;
      EXPECT_EQ(fast.histogram, ref.histogram) << w << "x" << h;
      for (int p = 0; p < 3; ++p) EXPECT_EQ(fast.samples[p], ref.samples[p]) << w << "x" << h;
    }
  }
}

}  // namespace
}  // namespace sr
