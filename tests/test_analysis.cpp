// The significance stage measured against the synthetic truth of
// stereoretarget-sample (clips generated in memory), plus unit tests of
// Eq. 1, Eq. 8, --protect, allocation and determinism.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <map>
#include <new>
#include <random>
#include <vector>

#include "runtime/analysis/significance.h"
#include "platform/mesh.h"
#include "tools/sample/sample_generator.h"

// Counts heap allocations, to check analyze() makes none after warm-up.
// (GCC sees malloc/free behind the replaced operators and warns about a
// mismatch that is not one.)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
namespace {
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace sr {
namespace {

AnalysisSettings settings_for(const sample::SampleGenerator& gen, Size target) {
  AnalysisSettings a;
  const Size eye = gen.settings().eye_size;
  int cols, rows;
  default_grid(eye, &cols, &rows);
  a.grid = GridSpec{cols, rows, eye.width, eye.height};
  a.eyes = 2;
  a.stored_width = gen.stored_eye_size().width;
  a.stored_height = gen.stored_eye_size().height;
  a.target_width = target.width;
  a.target_height = target.height;
  a.frame_rate = static_cast<double>(gen.settings().frame_rate.num) / gen.settings().frame_rate.den;
  return a;
}

// Area under the ROC curve of scores for positives against negatives, from
// 1024-bin histograms of scores in [0, 1] (ties count half).
struct Roc {
  std::vector<double> pos = std::vector<double>(1024, 0.0), neg = std::vector<double>(1024, 0.0);
  void add(float score, bool positive) {
    const int b = std::clamp(static_cast<int>(score * 1023.0f + 0.5f), 0, 1023);
    (positive ? pos : neg)[b] += 1;
  }
  double auc() const {
    double np = 0, nn = 0, acc = 0, neg_below = 0;
    for (int b = 0; b < 1024; ++b) np += pos[b], nn += neg[b];
    for (int b = 0; b < 1024; ++b) {
      acc += pos[b] * (neg_below + 0.5 * neg[b]);
      neg_below += neg[b];
    }
    return np > 0 && nn > 0 ? acc / (np * nn) : 0.0;
  }
};

struct ClipMetrics {
  double auc = 0;
  double stereo_consistency = 0;    // share of foreground pixels with the same id at the true match
  double temporal_consistency = 0;  // share keeping their id from t to t+1 along the true motion
  double worst_leak = 0;        // max over segments of the less covered object's share, whole clip
  double worst_frame_leak = 0;  // the same in the worst frame
  double worst_ellipse_error = 0;   // max over frames: |centre - weighted truth centroid| / width
  double mean_regions = 0;
  int degenerate_frames = 0;
};

ClipMetrics run_clip(const sample::SampleSettings& ss, Size target, int skip_frames = 1) {
  sample::SampleGenerator gen;
  EXPECT_TRUE(gen.open(ss).is_ok());
  SignificanceAnalyzer an;
  const AnalysisSettings as = settings_for(gen, target);
  EXPECT_TRUE(an.open(as).is_ok());
  GridSignificance g[2];
  g[0].allocate(as.grid), g[1].allocate(as.grid);
  const int W = ss.eye_size.width, H = ss.eye_size.height;
  ClipMetrics m;
  Roc roc;
  int64_t st_total = 0, st_same = 0, tm_total = 0, tm_same = 0;
  std::map<int, std::pair<int64_t, int64_t>> per_object_st, per_object_tm;  // object -> (same, total)
  struct Sample {
    int x, y, object, id;
  };
  std::vector<Sample> prev_samples;
  std::map<int32_t, std::map<int, int64_t>> clip_cover;
  std::map<int, int64_t> clip_area;
  sample::FrameTruth truth, prev_truth;
  int frames = 0;
  for (int t = 0; t < ss.frames; ++t) {
    EXPECT_TRUE(gen.render(t).is_ok());
    if (std::find(gen.cuts().begin(), gen.cuts().end(), t) != gen.cuts().end()) an.begin_scene(), prev_samples.clear();
    AnalysisFrameStats stats;
    EXPECT_TRUE(an.analyze(gen.stored_eye(0), &gen.stored_eye(1), t, &g[0], &g[1], &stats).is_ok());
    gen.frame_truth(&truth);
    // SR_ANALYSIS_DEBUG_DIR=DIR: the debug pictures of every 10th frame.
    if (const char* dir = std::getenv("SR_ANALYSIS_DEBUG_DIR"); dir != nullptr && t % 10 == 0) {
      EXPECT_TRUE(an.write_debug_images(dir, t).is_ok());
    }
    m.degenerate_frames += stats.degenerate ? 1 : 0;
    m.mean_regions += stats.regions;
    // Temporal: last frame's samples moved by their object's motion.
    for (const Sample& s : prev_samples) {
      const sample::EyeObject* a = prev_truth.eyes[0].find(s.object);
      const sample::EyeObject* b = truth.eyes[0].find(s.object);
      if (!a || !b) continue;
      const int x = s.x + b->shape_bbox.x - a->shape_bbox.x, y = s.y + b->shape_bbox.y - a->shape_bbox.y;
      if (gen.object_at(0, x, y) != s.object) continue;
      ++tm_total;
      const bool same = an.segment_id_at(0, x + 0.5, y + 0.5) == s.id;
      tm_same += same ? 1 : 0;
      per_object_tm[s.object].first += same, ++per_object_tm[s.object].second;
    }
    prev_samples.clear();
    // Per frame: segment -> object pixel counts (left eye, 2-px lattice).
    std::map<int32_t, std::map<int, int>> cover;
    std::map<int, int> area;
    double cx = 0, cy = 0, cw = 0;
    for (int y = 1; y < H; y += 2)
      for (int x = 1; x < W; x += 2) {
        const int obj = gen.object_at(0, x, y);
        const float sal = an.saliency_at(0, x + 0.5, y + 0.5);
        if (t >= skip_frames) roc.add(sal, obj != 0);
        if (obj == 0) continue;
        const int32_t id = an.segment_id_at(0, x + 0.5, y + 0.5);
        ++cover[id][obj];
        ++area[obj];
        const float sig = an.significance_at(0, x + 0.5, y + 0.5);
        cx += sig * (x + 0.5), cy += sig * (y + 0.5), cw += sig;
        prev_samples.push_back(Sample{x, y, obj, id});
        const sample::EyeObject* o = truth.eyes[0].find(obj);
        const int xr = x - o->disparity;
        if (gen.object_at(1, xr, y) == obj) {
          ++st_total;
          const bool same = an.segment_id_at(1, xr + 0.5, y + 0.5) == id;
          st_same += same ? 1 : 0;
          per_object_st[obj].first += same, ++per_object_st[obj].second;
        }
      }
    if (std::getenv("SR_ANALYSIS_VERBOSE")) {
      std::map<int, std::vector<std::pair<int, int>>> by_obj;
      for (const auto& [id, objs] : cover)
        for (const auto& [obj, c] : objs) by_obj[obj].push_back({c, id});
      for (auto& [obj, v] : by_obj) {
        std::sort(v.rbegin(), v.rend());
        std::printf("t %d obj %d:", t, obj);
        for (std::size_t k = 0; k < std::min<std::size_t>(5, v.size()); ++k)
          std::printf(" %d:%.2f", v[k].second, static_cast<double>(v[k].first) / area[obj]);
        std::printf("\n");
      }
    }
    // A segment covering two objects: the share of the less covered one
    // (|S and X| / |X|), per frame and over the clip.
    for (const auto& [id, objs] : cover) {
      std::vector<double> shares;
      for (const auto& [obj, c] : objs) {
        shares.push_back(static_cast<double>(c) / area[obj]);
        clip_cover[id][obj] += c;
      }
      if (shares.size() < 2) continue;
      std::sort(shares.rbegin(), shares.rend());
      m.worst_frame_leak = std::max(m.worst_frame_leak, shares[1]);
    }
    for (const auto& [obj, a] : area) clip_area[obj] += a;
    const Ellipse& el = an.ellipse(0);
    if (cw > 0 && el.valid && t >= skip_frames) {
      const double err = std::hypot(el.cx - cx / cw, el.cy - cy / cw) / W;
      m.worst_ellipse_error = std::max(m.worst_ellipse_error, err);
    }
    prev_truth = truth;
    ++frames;
  }
  for (const auto& [id, objs] : clip_cover) {
    std::vector<double> shares;
    for (const auto& [obj, c] : objs) shares.push_back(static_cast<double>(c) / clip_area[obj]);
    if (shares.size() < 2) continue;
    std::sort(shares.rbegin(), shares.rend());
    m.worst_leak = std::max(m.worst_leak, shares[1]);
  }
  m.auc = roc.auc();
  m.stereo_consistency = st_total ? static_cast<double>(st_same) / st_total : 0;
  m.temporal_consistency = tm_total ? static_cast<double>(tm_same) / tm_total : 0;
  m.mean_regions /= std::max(1, frames);
  std::printf("clip seed %u pan %.2f objects %d: AUC %.4f, stereo %.4f, temporal %.4f, leak %.4f (frame %.4f), ellipse %.4f W, "
              "regions %.1f, degenerate %d\n",
              ss.seed, ss.pan_px_per_frame, ss.objects, m.auc, m.stereo_consistency, m.temporal_consistency,
              m.worst_leak, m.worst_frame_leak, m.worst_ellipse_error, m.mean_regions, m.degenerate_frames);
  for (const auto& [obj, v] : per_object_st) {
    const auto& tv = per_object_tm[obj];
    const sample::TruthObject* o = nullptr;
    for (const auto& to : gen.objects())
      if (to.id == obj) o = &to;
    std::printf("  object %d (%s, %s, d %d): stereo %.3f of %lld, temporal %.3f of %lld\n", obj, o ? o->shape.c_str() : "?",
                o ? o->motion.c_str() : "?", o ? o->disparity : 0, static_cast<double>(v.first) / std::max<int64_t>(1, v.second),
                static_cast<long long>(v.second), static_cast<double>(tv.first) / std::max<int64_t>(1, tv.second),
                static_cast<long long>(tv.second));
  }
  return m;
}

sample::SampleSettings panning_clip(uint32_t seed) {
  sample::SampleSettings ss;
  ss.eye_size = Size{640, 360};
  ss.frames = 30;
  ss.objects = 3;
  ss.pan_px_per_frame = 2.5;
  ss.seed = seed;
  return ss;
}

TEST(AnalysisTruth, DISABLED_Seeds) {
  const uint32_t first = std::getenv("SEED") ? std::atoi(std::getenv("SEED")) : 2;
  const uint32_t last = std::getenv("SEED") ? first : 7;
  for (uint32_t seed = first; seed <= last; ++seed) {
    sample::SampleSettings ss = panning_clip(seed);
    ss.objects = 2 + seed % 3;
    ss.pan_px_per_frame = seed % 2 ? -1.5 : 3.0;
    run_clip(ss, Size{480, 360});
  }
}

TEST(AnalysisTruth, PanningClip) {
  const ClipMetrics m = run_clip(panning_clip(1), Size{480, 360});
  EXPECT_GE(m.auc, 0.85);
  EXPECT_GE(m.stereo_consistency, 0.90);
  EXPECT_GE(m.temporal_consistency, 0.90);
  EXPECT_LE(m.worst_leak, 0.10);
  // The ellipse (Eq. 7) also covers what moves against the camera
  // (update_watch), which the truth's objects do only in part: 0.111.
  EXPECT_LE(m.worst_ellipse_error, 0.12);
  EXPECT_GE(m.mean_regions, 20);
  EXPECT_LE(m.mean_regions, 2000);
}

}  // namespace
}  // namespace sr

namespace sr {
namespace {

// ---------------------------------------------------------------------------
// Eq. 8: lambda(d) = (c + kappa/d)^(kappa/d), c = 2.7, kappa = 60.

TEST(AnalysisEq8, ExactValues) {
  // d = kappa: (2.7 + 1)^1.
  EXPECT_DOUBLE_EQ(boundary_weight(60.0), 3.7);
  // d = 2 kappa: sqrt(3.2).
  EXPECT_NEAR(boundary_weight(120.0), std::sqrt(3.2), 1e-12);
  // d = kappa / 2: 4.7^2; d = kappa / 3: 5.7^3; d = 6: 12.7^10.
  EXPECT_NEAR(boundary_weight(30.0), 4.7 * 4.7, 1e-12);
  EXPECT_NEAR(boundary_weight(20.0), 5.7 * 5.7 * 5.7, 1e-9);
  EXPECT_NEAR(boundary_weight(6.0) / std::pow(12.7, 10.0), 1.0, 1e-12);
  // Other constants.
  EXPECT_NEAR(boundary_weight(10.0, 2.0, 20.0), 16.0, 1e-12);
  // Inside / on the content: infinite.
  EXPECT_TRUE(std::isinf(boundary_weight(0.0)));
  EXPECT_TRUE(std::isinf(boundary_weight(-1.0)));
}

TEST(AnalysisEq8, ShapeMonotoneToOne) {
  double prev = std::numeric_limits<double>::infinity();
  for (double d = 0.5; d < 1e6; d *= 1.1) {
    const double l = boundary_weight(d);
    EXPECT_LE(l, prev) << d;
    EXPECT_GE(l, 1.0) << d;
    prev = l;
  }
  EXPECT_NEAR(boundary_weight(1e6), 1.0, 1e-3);
  EXPECT_NEAR(boundary_weight(1e9), 1.0, 1e-6);
  // kappa sets the strength: a larger kappa constrains more at the same d.
  EXPECT_GT(boundary_weight(60.0, 2.7, 100.0), boundary_weight(60.0, 2.7, 60.0));
  EXPECT_GT(boundary_weight(60.0, 2.7, 60.0), boundary_weight(60.0, 2.7, 20.0));
}

// ---------------------------------------------------------------------------
// Eq. 1.

TEST(AnalysisEq1, ExactValues) {
  // Omega_i = s_i * Vbar / V_i; Vbar = 250.
  const double s[4] = {0.8, 0.4, 0.1, 0.05};
  const double v[4] = {100, 100, 700, 100};
  // Omega = 2.0, 1.0, 0.0357142..., 0.125: Omega_min = 0.25/7.
  float w[4];
  enhance_significance(s, v, 4, w);
  const double om = 0.1 * 250 / 700;
  EXPECT_FLOAT_EQ(w[0], 1.0f);
  EXPECT_FLOAT_EQ(w[1], static_cast<float>((0.4 - om) / (0.8 - om)));
  EXPECT_FLOAT_EQ(w[2], static_cast<float>(std::max(0.1, (0.1 - om) / (0.8 - om))));
  EXPECT_FLOAT_EQ(w[3], 0.1f);  // (0.05 - om) / (0.8 - om) < 0.1: clamped
}

TEST(AnalysisEq1, RangeAndOrder) {
  std::mt19937 rng(3);
  std::vector<double> s(200), v(200);
  std::vector<float> w(200);
  for (int i = 0; i < 200; ++i) s[i] = (rng() % 1000) / 1000.0, v[i] = 1 + rng() % 5000;
  enhance_significance(s.data(), v.data(), 200, w.data());
  for (int i = 0; i < 200; ++i) {
    EXPECT_GE(w[i], 0.1f);
    EXPECT_LE(w[i], 1.0f);
    for (int j = 0; j < 200; ++j)
      if (s[i] > s[j]) {
        EXPECT_GE(w[i], w[j]);  // enhancement keeps the order
      }
  }
  // All equal: nothing stands out, all 0.1.
  const double se[3] = {0.3, 0.3, 0.3}, ve[3] = {10, 10, 10};
  float we[3];
  enhance_significance(se, ve, 3, we);
  for (float x : we) EXPECT_FLOAT_EQ(x, 0.1f);
}

// ---------------------------------------------------------------------------

TEST(AnalysisProtect, Parse) {
  ProtectRegion p;
  ASSERT_TRUE(parse_protect("1.5-3:10,20,100,50", &p).is_ok());
  EXPECT_DOUBLE_EQ(p.t0, 1.5);
  EXPECT_DOUBLE_EQ(p.t1, 3.0);
  EXPECT_EQ(p.x, 10);
  EXPECT_EQ(p.y, 20);
  EXPECT_EQ(p.width, 100);
  EXPECT_EQ(p.height, 50);
  ASSERT_TRUE(parse_protect("0-0:0,0,1,1", &p).is_ok());
  for (const char* bad : {"", "1-2", "1:0,0,1,1", "2-1:0,0,1,1", "a-2:0,0,1,1", "1-2:0,0,1", "1-2:0,0,1,1,1",
                          "1-2:-1,0,1,1", "1-2:0,0,0,1", "1-2:0,0,1,x", "-1-2:0,0,1,1", "1-2:0,,1,1"}) {
    const Status st = parse_protect(bad, &p);
    EXPECT_FALSE(st.is_ok()) << bad;
    EXPECT_EQ(st.message().find('\n'), std::string::npos);
    EXPECT_EQ(st.message().rfind("--protect", 0), 0u) << st.message();
  }
}

sample::SampleSettings small_clip(int frames, double pan) {
  sample::SampleSettings ss;
  ss.eye_size = Size{640, 360};
  ss.frames = frames;
  ss.objects = 3;
  ss.pan_px_per_frame = pan;
  ss.seed = 11;
  return ss;
}

TEST(AnalysisProtect, MarkedContentIsSignificant) {
  sample::SampleGenerator gen;
  ASSERT_TRUE(gen.open(small_clip(4, 0)).is_ok());
  AnalysisSettings as = settings_for(gen, Size{480, 360});
  as.protect.push_back(ProtectRegion{0.05, 1.0, 0, 300, 120, 60});  // from frame 2 at 30 fps
  SignificanceAnalyzer an;
  ASSERT_TRUE(an.open(as).is_ok());
  GridSignificance g[2];
  g[0].allocate(as.grid), g[1].allocate(as.grid);
  for (int t = 0; t < 4; ++t) {
    ASSERT_TRUE(gen.render(t).is_ok());
    ASSERT_TRUE(an.analyze(gen.stored_eye(0), &gen.stored_eye(1), t, &g[0], &g[1], nullptr).is_ok());
    for (int e = 0; e < 2; ++e) {
      const float sig = an.significance_at(e, 60, 330), sal = an.saliency_at(e, 60, 330);
      if (t >= 2) {
        EXPECT_FLOAT_EQ(sig, 1.0f);
        EXPECT_FLOAT_EQ(sal, 1.0f);
        // The quad there is marked too (20 px cells: quad (3, 16)).
        EXPECT_FLOAT_EQ(g[e].quad_significance[16 * as.grid.cols + 3], 1.0f);
        // Marked content lies at the left edge: the left boundary is held there.
        EXPECT_GT(g[e].left[17], 1000.0f);
      }
    }
  }
  // A region outside the eye is refused at open.
  as.protect[0] = ProtectRegion{0, 1, 640, 0, 10, 10};
  EXPECT_FALSE(an.open(as).is_ok());
}

// ---------------------------------------------------------------------------

TEST(AnalysisGrid, OutputsAreSane) {
  sample::SampleGenerator gen;
  ASSERT_TRUE(gen.open(small_clip(3, 2)).is_ok());
  const AnalysisSettings as = settings_for(gen, Size{480, 360});  // narrower: left/right float
  SignificanceAnalyzer an;
  ASSERT_TRUE(an.open(as).is_ok());
  GridSignificance g[2];
  g[0].allocate(as.grid), g[1].allocate(as.grid);
  for (int t = 0; t < 3; ++t) {
    ASSERT_TRUE(gen.render(t).is_ok());
    ASSERT_TRUE(an.analyze(gen.stored_eye(0), &gen.stored_eye(1), t, &g[0], &g[1], nullptr).is_ok());
  }
  for (int e = 0; e < 2; ++e) {
    for (float v : g[e].top) EXPECT_TRUE(std::isinf(v));  // fixed axis
    for (float v : g[e].bottom) EXPECT_TRUE(std::isinf(v));
    for (float v : g[e].left) EXPECT_GE(v, 1.0f);
    for (float v : g[e].right) EXPECT_GE(v, 1.0f);
    for (int q = 0; q < as.grid.quad_count(); ++q) {
      EXPECT_GE(g[e].quad_object[q], 1);
      EXPECT_GE(g[e].quad_significance[q], 0.1f);
      EXPECT_LE(g[e].quad_significance[q], 1.0f);
    }
    EXPECT_FALSE(g[e].degenerate);
  }
  // Object ids of the quads exist in both eyes' object lists.
  std::vector<int32_t> ids;
  for (int i = 0; i < an.object_count(); ++i) ids.push_back(an.object(i).id);
  // (kWatchedObjectId: quads raised by what moves against the camera.)
  ids.push_back(kWatchedObjectId);
  for (int q = 0; q < as.grid.quad_count(); ++q)
    EXPECT_NE(std::find(ids.begin(), ids.end(), g[1].quad_object[q]), ids.end());
}

TEST(AnalysisDegenerate, UniformFrame) {
  AnalysisSettings as;
  as.grid = GridSpec{32, 18, 640, 360};
  as.stored_width = 640, as.stored_height = 360, as.target_width = 480, as.target_height = 360;
  SignificanceAnalyzer an;
  ASSERT_TRUE(an.open(as).is_ok());
  Image420 l, r;
  l.allocate(640, 360), r.allocate(640, 360);
  l.fill(120, 128, 128), r.fill(120, 128, 128);
  GridSignificance g[2];
  g[0].allocate(as.grid), g[1].allocate(as.grid);
  AnalysisFrameStats st;
  for (int t = 0; t < 3; ++t) ASSERT_TRUE(an.analyze(l, &r, t, &g[0], &g[1], &st).is_ok());
  EXPECT_TRUE(st.degenerate);
  EXPECT_TRUE(st.uniform);
  EXPECT_TRUE(g[0].degenerate);
  EXPECT_TRUE(g[1].degenerate);
}

// One small bright object on a flat field is the opposite of uniform: the
// test for clarification 10 must look at the most salient pixels, not at the
// 95th percentile, which for an object under 5 % of the frame lies in the
// background (a 20 000-frame soak lost 6 windows to this with three small
// objects in view).
TEST(AnalysisDegenerate, SmallObjectIsNotUniform) {
  AnalysisSettings as;
  as.grid = GridSpec{32, 18, 640, 360};
  as.stored_width = 640, as.stored_height = 360, as.target_width = 480, as.target_height = 360;
  SignificanceAnalyzer an;
  ASSERT_TRUE(an.open(as).is_ok());
  Image420 l, r;
  l.allocate(640, 360), r.allocate(640, 360);
  l.fill(120, 128, 128), r.fill(120, 128, 128);
  // 48 x 48 (1 % of the frame), disparity 6.
  for (int y = 160; y < 208; ++y)
    for (int x = 300; x < 348; ++x) l.row(0, y)[x] = 230, r.row(0, y)[x - 6] = 230;
  GridSignificance g[2];
  g[0].allocate(as.grid), g[1].allocate(as.grid);
  AnalysisFrameStats st;
  for (int t = 0; t < 3; ++t) ASSERT_TRUE(an.analyze(l, &r, t, &g[0], &g[1], &st).is_ok());
  EXPECT_FALSE(st.uniform);
  EXPECT_FALSE(st.degenerate);
  EXPECT_FALSE(g[0].degenerate);
}

TEST(AnalysisMono, RunsWithoutRightEye) {
  sample::SampleGenerator gen;
  ASSERT_TRUE(gen.open(small_clip(3, 1)).is_ok());
  AnalysisSettings as = settings_for(gen, Size{480, 360});
  as.eyes = 1;
  SignificanceAnalyzer an;
  ASSERT_TRUE(an.open(as).is_ok());
  GridSignificance g;
  g.allocate(as.grid);
  for (int t = 0; t < 3; ++t) {
    ASSERT_TRUE(gen.render(t).is_ok());
    ASSERT_TRUE(an.analyze(gen.stored_eye(0), nullptr, t, &g, nullptr, nullptr).is_ok());
  }
  EXPECT_TRUE(an.ellipse(0).valid);
}

// Half-width layout: analysis in display geometry from anamorphic eyes.
TEST(AnalysisTruth, SbsHalfLayout) {
  sample::SampleSettings ss = panning_clip(2);
  ss.layout = StereoLayout::kSbsHalf;
  ss.frames = 12;
  const ClipMetrics m = run_clip(ss, Size{480, 360});
  EXPECT_GE(m.auc, 0.85);
  EXPECT_GE(m.stereo_consistency, 0.85);
  EXPECT_GE(m.temporal_consistency, 0.85);
}

// A second panning clip, the other way, four objects.
TEST(AnalysisTruth, PanningClipLeftFourObjects) {
  sample::SampleSettings ss = panning_clip(7);
  ss.objects = 4;
  ss.pan_px_per_frame = -1.5;
  const ClipMetrics m = run_clip(ss, Size{480, 360});
  EXPECT_GE(m.auc, 0.85);
  EXPECT_GE(m.stereo_consistency, 0.90);
  EXPECT_GE(m.temporal_consistency, 0.90);
  EXPECT_LE(m.worst_leak, 0.10);
  EXPECT_LE(m.worst_ellipse_error, 0.10);
}

// Scene cuts: new objects get new ids; the analysis starts afresh.
TEST(AnalysisTruth, SceneCutStartsNewIds) {
  sample::SampleGenerator gen;
  sample::SampleSettings ss = small_clip(8, 1);
  ss.cuts = 1;
  ASSERT_TRUE(gen.open(ss).is_ok());
  const AnalysisSettings as = settings_for(gen, Size{480, 360});
  SignificanceAnalyzer an;
  ASSERT_TRUE(an.open(as).is_ok());
  GridSignificance g[2];
  g[0].allocate(as.grid), g[1].allocate(as.grid);
  int32_t max_before = 0;
  for (int t = 0; t < 8; ++t) {
    ASSERT_TRUE(gen.render(t).is_ok());
    if (t == gen.cuts()[0]) an.begin_scene();
    AnalysisFrameStats st;
    ASSERT_TRUE(an.analyze(gen.stored_eye(0), &gen.stored_eye(1), t, &g[0], &g[1], &st).is_ok());
    if (t < gen.cuts()[0]) {
      for (int i = 0; i < an.object_count(); ++i) max_before = std::max(max_before, an.object(i).id);
    } else if (t == gen.cuts()[0]) {
      EXPECT_EQ(st.new_regions, st.regions);
      for (int i = 0; i < an.object_count(); ++i) EXPECT_GT(an.object(i).id, max_before);
    }
  }
}

// ---------------------------------------------------------------------------

void run_for_hash(int frames, std::vector<uint32_t>* out) {
  sample::SampleGenerator gen;
  ASSERT_TRUE(gen.open(small_clip(frames, 2)).is_ok());
  const AnalysisSettings as = settings_for(gen, Size{480, 360});
  SignificanceAnalyzer an;
  ASSERT_TRUE(an.open(as).is_ok());
  GridSignificance g[2];
  g[0].allocate(as.grid), g[1].allocate(as.grid);
  for (int t = 0; t < frames; ++t) {
    ASSERT_TRUE(gen.render(t).is_ok());
    ASSERT_TRUE(an.analyze(gen.stored_eye(0), &gen.stored_eye(1), t, &g[0], &g[1], nullptr).is_ok());
    for (int e = 0; e < 2; ++e) {
      uint32_t h = 2166136261u;
      auto mix = [&](const void* p, std::size_t n) {
        const auto* b = static_cast<const unsigned char*>(p);
        for (std::size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 16777619u;
      };
      mix(g[e].left.data(), g[e].left.size() * 4), mix(g[e].right.data(), g[e].right.size() * 4);
      mix(g[e].top.data(), g[e].top.size() * 4), mix(g[e].bottom.data(), g[e].bottom.size() * 4);
      mix(g[e].quad_object.data(), g[e].quad_object.size() * 4);
      mix(g[e].quad_significance.data(), g[e].quad_significance.size() * 4);
      mix(an.saliency(e), sizeof(float) * an.analysis_width() * an.analysis_height());
      out->push_back(h);
    }
  }
}

TEST(AnalysisDeterminism, SameBitsTwice) {
  std::vector<uint32_t> a, b;
  run_for_hash(6, &a);
  run_for_hash(6, &b);
  ASSERT_EQ(a.size(), 12u);
  EXPECT_EQ(a, b);
}

TEST(AnalysisMemory, NoAllocationAfterWarmUp) {
  sample::SampleGenerator gen;
  ASSERT_TRUE(gen.open(small_clip(6, 2)).is_ok());
  const AnalysisSettings as = settings_for(gen, Size{480, 360});
  SignificanceAnalyzer an;
  ASSERT_TRUE(an.open(as).is_ok());
  GridSignificance g[2];
  g[0].allocate(as.grid), g[1].allocate(as.grid);
  // The counter fires (otherwise the check below would prove nothing).
  const long before_probe = g_allocations.load();
  { std::vector<int> probe(10); (void)probe; }
  ASSERT_GT(g_allocations.load(), before_probe);
  for (int t = 0; t < 6; ++t) {
    ASSERT_TRUE(gen.render(t).is_ok());
    AnalysisFrameStats st;
    const long before = g_allocations.load();
    const Status s = an.analyze(gen.stored_eye(0), &gen.stored_eye(1), t, &g[0], &g[1], &st);
    const long after = g_allocations.load();
    ASSERT_TRUE(s.is_ok());
    if (t >= 1) {
      EXPECT_EQ(after, before) << "frame " << t;
    }
    if (t == 3) an.begin_scene();  // a cut keeps the allocations too
  }
}

// analyze() in two steps (the retargeter decides the scene cut between
// them, on the scaled left eye, and calls begin_scene() there) gives the
// same bits as analyze() with begin_scene() before it; and
// analyze_prepared() needs a prepare() of its own.
TEST(AnalysisSplit, PrepareThenAnalyzePreparedIsAnalyze) {
  sample::SampleGenerator gen;
  sample::SampleSettings ss = small_clip(8, 2);
  ss.cuts = 1;
  ASSERT_TRUE(gen.open(ss).is_ok());
  const AnalysisSettings as = settings_for(gen, Size{480, 360});
  SignificanceAnalyzer whole, split;
  ASSERT_TRUE(whole.open(as).is_ok());
  ASSERT_TRUE(split.open(as).is_ok());
  GridSignificance gw[2], gs[2];
  for (int e = 0; e < 2; ++e) gw[e].allocate(as.grid), gs[e].allocate(as.grid);
  EXPECT_EQ(split.analyze_prepared(0, &gs[0], &gs[1], nullptr).code(), StatusCode::kInvalidArgument);
  const int n = whole.analysis_width() * whole.analysis_height();
  for (int t = 0; t < 8; ++t) {
    ASSERT_TRUE(gen.render(t).is_ok());
    const bool cut = t == gen.cuts()[0];
    if (cut) whole.begin_scene();
    AnalysisFrameStats sw, sp;
    ASSERT_TRUE(whole.analyze(gen.stored_eye(0), &gen.stored_eye(1), t, &gw[0], &gw[1], &sw).is_ok());
    ASSERT_TRUE(split.prepare(gen.stored_eye(0), &gen.stored_eye(1)).is_ok());
    if (cut) split.begin_scene();
    ASSERT_TRUE(split.analyze_prepared(t, &gs[0], &gs[1], &sp).is_ok());
    EXPECT_EQ(split.analyze_prepared(t, &gs[0], &gs[1], nullptr).code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(sw.regions, sp.regions) << t;
    EXPECT_EQ(sw.new_regions, sp.new_regions) << t;
    EXPECT_EQ(sw.camera_dx, sp.camera_dx) << t;
    EXPECT_EQ(sw.camera_dy, sp.camera_dy) << t;
    for (int e = 0; e < 2; ++e) {
      EXPECT_EQ(gw[e].left, gs[e].left) << t;
      EXPECT_EQ(gw[e].right, gs[e].right) << t;
      EXPECT_EQ(gw[e].top, gs[e].top) << t;
      EXPECT_EQ(gw[e].bottom, gs[e].bottom) << t;
      EXPECT_EQ(gw[e].quad_object, gs[e].quad_object) << t;
      EXPECT_EQ(gw[e].quad_significance, gs[e].quad_significance) << t;
      EXPECT_EQ(gw[e].degenerate, gs[e].degenerate) << t;
      EXPECT_TRUE(std::equal(whole.saliency(e), whole.saliency(e) + n, split.saliency(e))) << t;
      EXPECT_TRUE(std::equal(whole.segment_ids(e), whole.segment_ids(e) + n, split.segment_ids(e))) << t;
      for (int p = 0; p < 3; ++p)
        EXPECT_TRUE(std::equal(whole.analysis_plane(e, p), whole.analysis_plane(e, p) + n, split.analysis_plane(e, p)))
            << t;
    }
  }
}

TEST(AnalysisSettingsCheck, RejectsBadSettings) {
  AnalysisSettings as;
  as.grid = GridSpec{32, 18, 640, 360};
  as.stored_width = 640, as.stored_height = 360, as.target_width = 480, as.target_height = 360;
  SignificanceAnalyzer an;
  EXPECT_TRUE(an.open(as).is_ok());
  AnalysisSettings bad = as;
  bad.eyes = 3;
  EXPECT_FALSE(an.open(bad).is_ok());
  bad = as, bad.grid.cols = 0;
  EXPECT_FALSE(an.open(bad).is_ok());
  bad = as, bad.stored_width = 700;
  EXPECT_FALSE(an.open(bad).is_ok());
  bad = as, bad.colour_weight = bad.depth_weight = bad.motion_weight = 0;
  EXPECT_FALSE(an.open(bad).is_ok());
  // Wrong image size at analyze().
  Image420 small;
  small.allocate(320, 180);
  GridSignificance g[2];
  g[0].allocate(as.grid), g[1].allocate(as.grid);
  EXPECT_FALSE(an.analyze(small, &small, 0, &g[0], &g[1], nullptr).is_ok());
}

}  // namespace
// Without Debian's face cascades the people cue is off: the analysis still
// runs, and says so in one line that names the package.
TEST(AnalysisPeople, MissingCascadesAreAWarningNotAnError) {
  AnalysisSettings as;
  as.grid = GridSpec{32, 18, 640, 360};
  as.stored_width = 640, as.stored_height = 360, as.target_width = 480, as.target_height = 360;
  as.cascade_dir = "/nonexistent/opencv4";
  SignificanceAnalyzer an;
  ASSERT_TRUE(an.open(as).is_ok());
  EXPECT_NE(an.warning().find("opencv-data"), std::string::npos) << an.warning();
  EXPECT_EQ(an.warning().find('\n'), std::string::npos);
  Image420 left, right;
  left.allocate(640, 360), right.allocate(640, 360);
  left.fill(90), right.fill(90);
  GridSignificance g[2];
  g[0].allocate(as.grid), g[1].allocate(as.grid);
  EXPECT_TRUE(an.analyze(left, &right, 0, &g[0], &g[1], nullptr).is_ok());
  as.people_cue = false;
  ASSERT_TRUE(an.open(as).is_ok());
  EXPECT_TRUE(an.warning().empty());
}

}  // namespace sr
