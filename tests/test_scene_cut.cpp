// Scene cuts against the synthetic truth: precision and recall >= 0.95.
#include <gtest/gtest.h>

#include <set>

#include <algorithm>
#include <cstdio>
#include <vector>

#include "runtime/analysis/significance.h"
#include "runtime/scene_cut.h"
#include "tools/sample/sample_generator.h"

namespace sr {
namespace {

// The detector's input as the retargeter makes it: the left eye scaled by
// the analyser's prepare() (display = stored size here), its Y, U and V at
// the analysis size.
class AnalysisEye {
 public:
  void open(int width, int height) {
    AnalysisSettings as;
    as.grid = GridSpec{8, 6, width, height};
    as.eyes = 1;
    as.stored_width = width, as.stored_height = height;
    as.target_width = width * 3 / 4, as.target_height = height;
    ASSERT_TRUE(analyzer_.open(as).is_ok());
  }
  CutPlanes planes(const Image420& frame) {
    CutPlanes out;
    EXPECT_TRUE(analyzer_.prepare(frame, nullptr).is_ok());
    for (int p = 0; p < 3; ++p) {
      out.data[p] = analyzer_.analysis_plane(0, p);
      out.stride[p] = analyzer_.analysis_width();
    }
    out.width = analyzer_.analysis_width();
    out.height = analyzer_.analysis_height();
    return out;
  }

 private:
  SignificanceAnalyzer analyzer_;
};

// What the detector measured over some clips: at cuts, and inside scenes.
struct Ranges {
  double cut_hist_min = 1e9, cut_hist_max = 0, cut_thumb_min = 1e9, cut_thumb_max = 0;
  double in_hist_max = 0, in_thumb_max = 0;
};

struct Score {
  int true_positive = 0, false_positive = 0, false_negative = 0;
};

void score_clip(const sample::SampleSettings& settings, Score* score, Ranges* ranges = nullptr) {
  sample::SampleGenerator gen;
  ASSERT_TRUE(gen.open(settings).is_ok());
  const std::set<int> truth(gen.cuts().begin(), gen.cuts().end());
  AnalysisEye eye;
  eye.open(settings.eye_size.width, settings.eye_size.height);
  SceneCutDetector detector;
  for (int t = 0; t < settings.frames; ++t) {
    ASSERT_TRUE(gen.render(t).is_ok());
    const bool cut = detector.push(eye.planes(gen.eye(0)));
    const bool real = truth.count(t) > 0;
    if (cut && real) ++score->true_positive;
    if (cut && !real) ++score->false_positive;
    if (!cut && real) ++score->false_negative;
    if (ranges && t > 0) {
      const double h = detector.last_histogram_distance(), d = detector.last_thumbnail_difference();
      if (real) {
        ranges->cut_hist_min = std::min(ranges->cut_hist_min, h), ranges->cut_hist_max = std::max(ranges->cut_hist_max, h);
        ranges->cut_thumb_min = std::min(ranges->cut_thumb_min, d), ranges->cut_thumb_max = std::max(ranges->cut_thumb_max, d);
      } else {
        ranges->in_hist_max = std::max(ranges->in_hist_max, h), ranges->in_thumb_max = std::max(ranges->in_thumb_max, d);
      }
    }
  }
}

// The synthetic clips with cuts of PrecisionAndRecallOnSyntheticClips.
sample::SampleSettings cut_clip(uint32_t seed) {
  sample::SampleSettings s;
  s.eye_size = {320, 180};
  s.frames = 60;
  s.cuts = 1 + static_cast<int>(seed % 4);
  s.objects = static_cast<int>(seed % 5);
  s.pan_px_per_frame = (seed % 3) * 2.5 - 2.5;  // -2.5, 0, 2.5 px per frame
  s.seed = seed;
  return s;
}

// The fast pans of FastPanWithoutCutsNeverFires (640x360: analysed at
// 320x180 through 2x2 boxes).
sample::SampleSettings pan_clip(double pan) {
  sample::SampleSettings s;
  s.eye_size = {640, 360};
  s.frames = 90;
  s.objects = 4;
  s.pan_px_per_frame = pan;
  s.seed = 11;
  return s;
}

TEST(SceneCut, PrecisionAndRecallOnSyntheticClips) {
  Score score;
  int clips = 0;
  // Seeds 101-116: the thresholds were chosen on seeds 1-8, these are held out.
  for (uint32_t seed = 101; seed <= 116; ++seed) {
    score_clip(cut_clip(seed), &score);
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
  for (double pan : {-8.0, 4.0, 8.0}) score_clip(pan_clip(pan), &score);
  EXPECT_EQ(score.false_positive, 0);
}

// The ranges of scene_cut.h's comment, measured: cuts against frames inside
// a scene, over the clips above. Every cut passes the soft test (histogram
// above kHistogramSoft and thumbnail above kThumbnailCut), no frame inside a
// scene passes either half of it.
TEST(SceneCut, MeasuredRanges) {
  Ranges cuts, pans;
  Score score;
  for (uint32_t seed = 101; seed <= 116; ++seed) score_clip(cut_clip(seed), &score, &cuts);
  for (double pan : {-8.0, 4.0, 8.0}) score_clip(pan_clip(pan), &score, &pans);
  std::printf("cuts: histogram distance %.4f-%.4f, thumbnail difference %.3f-%.3f\n", cuts.cut_hist_min,
              cuts.cut_hist_max, cuts.cut_thumb_min, cuts.cut_thumb_max);
  std::printf("inside scenes: histogram distance <= %.4f (pans %.4f), thumbnail difference <= %.3f (pans %.3f)\n",
              cuts.in_hist_max, pans.in_hist_max, cuts.in_thumb_max, pans.in_thumb_max);
  EXPECT_GT(cuts.cut_hist_min, SceneCutDetector::kHistogramSoft);
  EXPECT_GT(cuts.cut_thumb_min, SceneCutDetector::kThumbnailCut);
  for (const Ranges* r : {&cuts, &pans}) {
    EXPECT_LT(r->in_hist_max, SceneCutDetector::kHistogramSoft);
    EXPECT_LT(r->in_thumb_max, SceneCutDetector::kThumbnailCut);
  }
}

TEST(SceneCut, FirstFrameIsNoCutAndResetForgets) {
  Image420 a, b;
  a.allocate(64, 48);
  b.allocate(64, 48);
  a.fill(30, 100, 100);
  b.fill(220, 160, 90);
  AnalysisEye eye;
  eye.open(64, 48);
  SceneCutDetector d;
  EXPECT_FALSE(d.push(eye.planes(a)));
  EXPECT_TRUE(d.push(eye.planes(b)));
  d.reset();
  EXPECT_FALSE(d.push(eye.planes(a)));
}

}  // namespace
}  // namespace sr

namespace sr {
namespace {

// The fast signature (column sums per band, interleaved histograms) against
// the plain loops, on random planes of odd and even sizes (row strides
// wider than the rows: the padding is never read), on flat ones (every
// sample in one histogram bin), and on planes wider than the fast path's
// column buffer.
TEST(SceneCut, FastSignatureMatchesReference) {
  uint32_t state = 12345;
  auto next = [&] {
    state = state * 1664525u + 1013904223u;
    return static_cast<uint8_t>(state >> 24);
  };
  for (const auto& [w, h] : {std::pair{1, 1}, std::pair{16, 16}, std::pair{33, 35}, std::pair{130, 67},
                             std::pair{320, 180}, std::pair{320, 240}, std::pair{641, 361}, std::pair{4097, 37}}) {
    for (bool flat : {false, true}) {
      std::vector<uint8_t> planes[3];
      CutPlanes view;
      for (int p = 0; p < 3; ++p) {
        const int stride = w + 3 + p;
        planes[p].resize(static_cast<std::size_t>(stride) * h);
        for (uint8_t& v : planes[p]) v = flat ? 200 : next();
        view.data[p] = planes[p].data();
        view.stride[p] = stride;
      }
      view.width = w, view.height = h;
      SceneCutDetector::Signature fast, ref;
      SceneCutDetector::compute(view, &fast);
      SceneCutDetector::compute_reference(view, &ref);
      EXPECT_EQ(fast.thumb, ref.thumb) << w << "x" << h;
      EXPECT_EQ(fast.histogram, ref.histogram) << w << "x" << h;
      for (int p = 0; p < 3; ++p) EXPECT_EQ(fast.samples[p], ref.samples[p]) << w << "x" << h;
      for (int p = 0; p < 3; ++p) EXPECT_EQ(ref.samples[p], static_cast<uint32_t>(w) * h) << w << "x" << h;
    }
  }
}

}  // namespace
}  // namespace sr
