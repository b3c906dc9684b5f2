// The fast kernels of the significance stage against their plain versions,
// on the same random input (as checkasm does): they must give the same bits.
//   VolumeSegmenter   vs ReferenceVolumeSegmenter (segmentation_ref.cpp)
//   BoxDownscaler::run vs BoxDownscaler::run_reference
//   BilinearUpscaler  vs upscale_bilinear
//   box_mean          vs box_mean_reference
//   wide_box_mean     vs wide_box_mean_reference
//   DisparityMatcher::run vs DisparityMatcher::run_reference
//   histogram_quantiles vs histogram_quantile_reference
//   weighted_histogram_quantiles vs histogram_quantile_reference of the expanded values
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <random>
#include <vector>

#include "runtime/analysis/kernels.h"
#include "runtime/analysis/segmentation.h"
#include "runtime/analysis/segmentation_ref.h"

namespace sr::analysis {
namespace {

// Piecewise-flat planes (random rectangles) with noise: large regions, small
// specks and texture, so every merge rule of the segmenter gets work.
void random_features(std::mt19937& rng, int w, int h, int shift, Plane8 planes[kFeatures]) {
  std::uniform_int_distribution<int> u8(0, 255), noise(-3, 3), coin(0, 9);
  for (int p = 0; p < kFeatures; ++p) planes[p].allocate(w, h, static_cast<uint8_t>(u8(rng)));
  for (int k = 0; k < 24; ++k) {
    std::uniform_int_distribution<int> xs(0, w - 1), ys(0, h - 1);
    const int x0 = xs(rng), y0 = ys(rng), x1 = std::min(w, x0 + 4 + xs(rng) / 2), y1 = std::min(h, y0 + 4 + ys(rng) / 2);
    const int vals[kFeatures] = {u8(rng), u8(rng), u8(rng), u8(rng)};
    for (int p = 0; p < kFeatures; ++p)
      for (int y = y0; y < y1; ++y)
        for (int x = std::max(0, x0 + shift); x < std::min(w, x1 + shift); ++x) planes[p].at(x, y) = static_cast<uint8_t>(vals[p]);
  }
  for (int p = 0; p < kFeatures; ++p)
    for (auto& v : planes[p].px)
      if (coin(rng) < 3) v = static_cast<uint8_t>(std::clamp(v + noise(rng), 0, 255));
}

void compare_segmenters(const SegmenterSettings& ss, uint32_t seed) {
  VolumeSegmenter fast;
  ReferenceVolumeSegmenter ref;
  fast.open(ss), ref.open(ss);
  std::mt19937 rng(seed);
  const int w = ss.width, h = ss.height;
  Plane8 l[kFeatures], r[kFeatures];
  PlaneF disp;
  disp.allocate(w, h);
  std::uniform_real_distribution<float> dd(-3.0f, 6.0f), gm(-2.5f, 2.5f);
  for (int t = 0; t < 6; ++t) {
    random_features(rng, w, h, 0, l);
    random_features(rng, w, h, -2, r);
    for (auto& d : disp.px) d = dd(rng);
    if (t == 3) fast.reset(), ref.reset();
    const Plane8* fl[kFeatures] = {&l[0], &l[1], &l[2], &l[3]};
    const Plane8* fr[kFeatures] = {&r[0], &r[1], &r[2], &r[3]};
    const float gx = gm(rng), gy = gm(rng);
    fast.run(fl, ss.stereo ? fr : nullptr, ss.stereo ? &disp : nullptr, gx, gy);
    ref.run(fl, ss.stereo ? fr : nullptr, ss.stereo ? &disp : nullptr, gx, gy);
    ASSERT_EQ(fast.count(), ref.count()) << "frame " << t;
    ASSERT_EQ(fast.next_id(), ref.next_id()) << "frame " << t;
    for (int c = 0; c < fast.count(); ++c) {
      ASSERT_EQ(fast.id(c), ref.id(c)) << "frame " << t << " component " << c;
      ASSERT_EQ(fast.previous(c), ref.previous(c)) << "frame " << t << " component " << c;
    }
    for (int e = 0; e < (ss.stereo ? 2 : 1); ++e)
      ASSERT_EQ(std::memcmp(fast.labels(e), ref.labels(e), sizeof(int32_t) * w * h), 0) << "frame " << t << " eye " << e;
  }
}

TEST(AnalysisKernels, SegmenterMatchesReferenceStereo) {
  SegmenterSettings ss;
  ss.width = 96, ss.height = 54;
  for (uint32_t seed = 1; seed <= 4; ++seed) compare_segmenters(ss, seed);
}

TEST(AnalysisKernels, SegmenterMatchesReferenceOtherSettings) {
  SegmenterSettings ss;
  ss.width = 61, ss.height = 37;  // odd sizes
  ss.saliency_weight_q = 3, ss.luma_weight_q = 4, ss.k = 150, ss.min_size = 40;
  compare_segmenters(ss, 11);
  ss.stereo = false;
  compare_segmenters(ss, 12);
}

// Weights that saturate the last bin (luma 8/4 and saliency 4/4 per level:
// up to 5100 quarter levels), and a large minimum size with a small k, so
// most FH components are small: the small-component pass (its edges
// collected from the weight arrays, then sorted) does most of the work.
TEST(AnalysisKernels, SegmenterMatchesReferenceSaturatedAndManySmall) {
  SegmenterSettings ss;
  ss.width = 80, ss.height = 45;
  ss.luma_weight_q = 8, ss.saliency_weight_q = 4;
  compare_segmenters(ss, 21);
  ss.luma_weight_q = 2, ss.saliency_weight_q = 0;
  ss.k = 40, ss.min_size = 300;
  compare_segmenters(ss, 22);
  ss.stereo = false;
  compare_segmenters(ss, 23);
}

TEST(AnalysisKernels, BoxDownscalerMatchesReference) {
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> u8(0, 255);
  const int sizes[][4] = {{1920, 1080, 320, 180}, {960, 540, 320, 180}, {640, 360, 320, 180}, {320, 180, 320, 180},
                          {1000, 701, 333, 97},   {4096, 2160, 32, 16}, {77, 45, 19, 16},      {1280, 720, 160, 90}};
  for (const auto& sz : sizes) {
    const int sw = sz[0], sh = sz[1], stride = sw + 13;
    std::vector<uint8_t> src(static_cast<std::size_t>(stride) * sh);
    for (auto& v : src) v = static_cast<uint8_t>(u8(rng));
    BoxDownscaler d;
    d.open(sw, sh, sz[2], sz[3]);
    Plane8 a, b;
    a.allocate(sz[2], sz[3]), b.allocate(sz[2], sz[3]);
    d.run(src.data(), stride, &a);
    d.run_reference(src.data(), stride, &b);
    EXPECT_EQ(a.px, b.px) << sw << "x" << sh << " -> " << sz[2] << "x" << sz[3];
  }
}

TEST(AnalysisKernels, BilinearUpscalerMatchesReference) {
  std::mt19937 rng(6);
  std::uniform_real_distribution<float> v(-10.0f, 10.0f);
  const int sizes[][4] = {{160, 90, 320, 180}, {33, 17, 100, 61}, {1, 1, 8, 8}, {50, 40, 51, 41},
                          {33, 17, 66, 34}, {2, 2, 4, 4}, {1, 3, 2, 6}, {7, 5, 14, 5}};
  for (const auto& sz : sizes) {
    PlaneF in, a, b;
    in.allocate(sz[0], sz[1]), a.allocate(sz[2], sz[3]), b.allocate(sz[2], sz[3]);
    for (auto& x : in.px) x = v(rng);
    BilinearUpscaler up;
    up.open(sz[0], sz[1], sz[2], sz[3]);
    for (float scale : {1.0f, 2.0f, 0.37f}) {
      up.run(in, scale, &a);
      upscale_bilinear(in, scale, &b);
      EXPECT_EQ(std::memcmp(a.px.data(), b.px.data(), sizeof(float) * a.px.size()), 0) << sz[0] << "x" << sz[1];
    }
  }
}

TEST(AnalysisKernels, DisparityMatcherMatchesReference) {
  std::mt19937 rng(9);
  std::uniform_int_distribution<int> u8(0, 255), shift(-5, 5), coin(0, 9);
  // (w, h, range, radius): the analysis's coarse size, odd sizes, planes
  // smaller than the window, other radii.
  const int cases[][4] = {{160, 90, 6, 3}, {37, 23, 4, 3}, {9, 5, 2, 3}, {6, 2, 3, 3}, {50, 31, 5, 2}, {40, 20, 3, 1}};
  for (const auto& c : cases) {
    const int w = c[0], h = c[1];
    Plane8 l, r;
    l.allocate(w, h), r.allocate(w, h);
    // Textured rectangles shifted between the eyes, plus noise and flat areas.
    for (auto& p : l.px) p = static_cast<uint8_t>(coin(rng) < 5 ? 100 : u8(rng));
    const int s = shift(rng);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) r.at(x, y) = coin(rng) == 0 ? static_cast<uint8_t>(u8(rng)) : l.at(std::clamp(x + s, 0, w - 1), y);
    DisparityMatcher m;
    m.open(w, h, c[2], c[3]);
    PlaneF da, ca, db, cb;
    da.allocate(w, h), ca.allocate(w, h), db.allocate(w, h), cb.allocate(w, h);
    for (int rep = 0; rep < 2; ++rep) {  // twice: no state carried between frames
      m.run(l, r, &da, &ca);
      m.run_reference(l, r, &db, &cb);
      EXPECT_EQ(std::memcmp(da.px.data(), db.px.data(), sizeof(float) * da.px.size()), 0) << w << "x" << h;
      EXPECT_EQ(std::memcmp(ca.px.data(), cb.px.data(), sizeof(float) * ca.px.size()), 0) << w << "x" << h;
    }
  }
}

// The row-by-row matcher (all candidates per row) against the plain one
// where the candidates outnumber the rows or reach past the row (range >=
// width), with saturated and equal costs (flat and constant planes), and
// the same matcher reused for another pair.
TEST(AnalysisKernels, DisparityMatcherMatchesReferenceManyCandidates) {
  std::mt19937 rng(21);
  std::uniform_int_distribution<int> u8(0, 255), coin(0, 3);
  const int cases[][4] = {{5, 8, 7, 2}, {64, 3, 9, 1}, {16, 16, 15, 3}, {160, 90, 12, 3}, {3, 1, 4, 1}};
  for (const auto& c : cases) {
    const int w = c[0], h = c[1];
    DisparityMatcher m;
    m.open(w, h, c[2], c[3]);
    for (int kind = 0; kind < 3; ++kind) {  // random, flat with spots, constant
      Plane8 l, r;
      l.allocate(w, h), r.allocate(w, h);
      for (std::size_t i = 0; i < l.px.size(); ++i) {
        l.px[i] = static_cast<uint8_t>(kind == 0 ? u8(rng) : kind == 1 ? (coin(rng) == 0 ? 255 : 0) : 77);
        r.px[i] = static_cast<uint8_t>(kind == 0 ? u8(rng) : kind == 1 ? (coin(rng) == 0 ? 255 : 0) : 77);
      }
      PlaneF da, ca, db, cb;
      da.allocate(w, h), ca.allocate(w, h), db.allocate(w, h), cb.allocate(w, h);
      m.run(l, r, &da, &ca);
      m.run_reference(l, r, &db, &cb);
      EXPECT_EQ(std::memcmp(da.px.data(), db.px.data(), sizeof(float) * da.px.size()), 0) << w << "x" << h << " " << kind;
      EXPECT_EQ(std::memcmp(ca.px.data(), cb.px.data(), sizeof(float) * ca.px.size()), 0) << w << "x" << h << " " << kind;
    }
  }
}

TEST(AnalysisKernels, BoxMeanMatchesReference) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> v(-1.0f, 1.0f);
  std::uniform_int_distribution<int> coin(0, 9);
  const int sizes[][2] = {{160, 90}, {320, 180}, {33, 17}, {5, 4}, {4, 7}, {2, 3}, {1, 1}};
  for (const auto& sz : sizes) {
    PlaneF in, tmp, a, b;
    in.allocate(sz[0], sz[1]), tmp.allocate(sz[0], sz[1]), a.allocate(sz[0], sz[1]), b.allocate(sz[0], sz[1]);
    // Signed zeros and repeated values too: the sums must start from the same 0.
    for (auto& x : in.px) x = coin(rng) == 0 ? -0.0f : coin(rng) == 1 ? 0.0f : v(rng);
    for (int r = 0; r <= 3; ++r) {
      box_mean(in, r, &tmp, &a);
      box_mean_reference(in, r, &tmp, &b);
      EXPECT_EQ(std::memcmp(a.px.data(), b.px.data(), sizeof(float) * a.px.size()), 0) << sz[0] << "x" << sz[1] << " r " << r;
    }
  }
}

TEST(AnalysisKernels, WideBoxMeanMatchesReference) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<float> v(-12.0f, 12.0f);
  const int sizes[][2] = {{160, 90}, {33, 17}, {5, 4}, {1, 1}};
  for (const auto& sz : sizes) {
    PlaneF in, a, b;
    in.allocate(sz[0], sz[1]), a.allocate(sz[0], sz[1]), b.allocate(sz[0], sz[1]);
    std::vector<int64_t> sat(static_cast<std::size_t>(sz[0] + 1) * (sz[1] + 1));
    for (auto& x : in.px) x = v(rng);
    for (int r : {0, 1, 3, 20, 200}) {
      wide_box_mean(in, r, sat.data(), &a);
      wide_box_mean_reference(in, r, &b);
      EXPECT_EQ(std::memcmp(a.px.data(), b.px.data(), sizeof(float) * a.px.size()), 0) << sz[0] << "x" << sz[1] << " r " << r;
      // And it is a box mean, to the fixed point's resolution.
      PlaneF tmp, c;
      tmp.allocate(sz[0], sz[1]), c.allocate(sz[0], sz[1]);
      if (r <= 20) {
        box_mean_reference(in, r, &tmp, &c);
        for (std::size_t i = 0; i < c.px.size(); ++i) EXPECT_NEAR(a.px[i], c.px[i], 1e-4) << i;
      }
    }
  }
}

TEST(AnalysisKernels, HistogramQuantilesMatchReference) {
  std::mt19937 rng(8);
  std::uniform_real_distribution<float> v(-0.1f, 1.1f);
  std::uniform_int_distribution<int> coin(0, 3);
  std::vector<uint32_t> hist(4 * kQuantileBins);
  const double qs[] = {0.0, 0.3, 0.5, 0.95, 0.995, 1.0};
  for (int count : {1, 3, 4, 7, 1000, 57600}) {
    std::vector<float> values(count);
    for (auto& x : values) x = coin(rng) == 0 ? 0.0f : v(rng);  // mostly one bin, as saliency is
    float out[6];
    histogram_quantiles(values.data(), count, qs, 6, hist.data(), out);
    for (int k = 0; k < 6; ++k) EXPECT_EQ(out[k], histogram_quantile_reference(values.data(), count, qs[k])) << count << " q " << qs[k];
  }
}

// The colour cue takes its median over the occupied colour bins with their
// pixel counts: the same quantiles as over the expanded values.
TEST(AnalysisKernels, WeightedHistogramQuantilesMatchExpanded) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> v(-0.1f, 1.1f);
  std::uniform_int_distribution<int> coin(0, 3), weight(0, 40);
  std::vector<uint32_t> hist(kQuantileBins);
  const double qs[] = {0.0, 0.3, 0.5, 0.95, 0.995, 1.0};
  for (int count : {1, 2, 5, 64, 1024}) {
    std::vector<float> values(count), expanded;
    std::vector<uint32_t> weights(count);
    for (int i = 0; i < count; ++i) {
      values[i] = coin(rng) == 0 ? 0.0f : v(rng);
      weights[i] = coin(rng) == 0 ? 0u : static_cast<uint32_t>(weight(rng));  // absent values too
      expanded.insert(expanded.end(), weights[i], values[i]);
    }
    if (expanded.empty()) weights[0] = 1, expanded.push_back(values[0]);
    const int total = static_cast<int>(expanded.size());
    float out[6];
    weighted_histogram_quantiles(values.data(), weights.data(), count, total, qs, 6, hist.data(), out);
    for (int k = 0; k < 6; ++k)
      EXPECT_EQ(out[k], histogram_quantile_reference(expanded.data(), total, qs[k])) << count << " q " << qs[k];
  }
}

}  // namespace
}  // namespace sr::analysis
