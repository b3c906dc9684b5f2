// The synthetic stereo clip generator: its truth must be exact, because the
// retargeting metrics and later tests are measured against it.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <new>
#include <numbers>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "platform/alloc_counter.h"  // SR_SANITIZER_OWNS_MALLOC
#include "tests/test_support.h"
#include "tools/sample/sample_generator.h"
#include "tools/sample/truth.h"

// Counting allocator: proves render() does not allocate (STYLE.md point 2).
// Sanitizers bring their own operator new, so there the test is skipped.
#if SR_SANITIZER_OWNS_MALLOC
#define SR_COUNTING_NEW 0
#else
#define SR_COUNTING_NEW 1
#endif
namespace {
std::atomic<bool> g_count_allocations{false};
std::atomic<long> g_allocations{0};
}  // namespace

#if SR_COUNTING_NEW
// GCC flags malloc/free inside replaced operators as mismatched once they
// are inlined; they are matched by construction here.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  if (g_count_allocations.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
#endif

namespace sr::sample {
namespace {

using test::bin;
using test::run;
using test::scratch_dir;

SampleSettings make_settings(int frames = 30, uint32_t seed = 1, StereoLayout layout = StereoLayout::kSbs) {
  SampleSettings s;
  s.frames = frames;
  s.seed = seed;
  s.layout = layout;
  return s;
}

// Copy of one rendered eye: luma and the owning object id per pixel.
struct EyeCopy {
  int w = 0, h = 0;
  std::vector<uint8_t> y;
  std::vector<int> ids;
  uint8_t Y(int x, int yy) const { return y[static_cast<std::size_t>(yy) * w + x]; }
  int id(int x, int yy) const { return ids[static_cast<std::size_t>(yy) * w + x]; }
};
EyeCopy copy_eye(const SampleGenerator& g, int e) {
  EyeCopy c;
  const Image420& img = g.eye(e);
  c.w = img.width(), c.h = img.height();
  c.y.resize(static_cast<std::size_t>(c.w) * c.h);
  c.ids.resize(c.y.size());
  for (int y = 0; y < c.h; ++y)
    for (int x = 0; x < c.w; ++x) {
      c.y[static_cast<std::size_t>(y) * c.w + x] = img.row(0, y)[x];
      c.ids[static_cast<std::size_t>(y) * c.w + x] = g.object_at(e, x, y);
    }
  return c;
}

// Checks the per-object truth of one eye: runs well formed, area, tight bbox,
// centroid (pixel centres, x + 0.5) and agreement with the label map.
void check_eye_truth(const SampleGenerator& g, const EyeTruth& eye, int e, Size size, const std::string& where) {
  std::vector<uint8_t> owner(static_cast<std::size_t>(size.width) * size.height, 0);
  std::vector<uint8_t> bitmap;
  int previous_id = 0;
  for (const EyeObject& o : eye.objects) {
    SCOPED_TRACE(where + " object " + std::to_string(o.id));
    EXPECT_GT(o.id, previous_id) << "objects are listed by increasing id";
    previous_id = o.id;
    ASSERT_GT(o.area, 0);
    int64_t total = 0;
    for (std::size_t i = 0; i < o.runs.size(); ++i) {
      const MaskRun& r = o.runs[i];
      ASSERT_GT(r.length, 0);
      ASSERT_GE(r.x, 0);
      ASSERT_LE(r.x + r.length, size.width);
      ASSERT_GE(r.y, 0);
      ASSERT_LT(r.y, size.height);
      if (i > 0) {
        const MaskRun& p = o.runs[i - 1];
        ASSERT_TRUE(p.y < r.y || (p.y == r.y && p.x + p.length < r.x)) << "runs sorted, disjoint, not adjacent";
      }
      total += r.length;
    }
    EXPECT_EQ(total, o.area);
    decode_mask(o.runs, size, &bitmap);
    double sx = 0, sy = 0;
    int64_t n = 0;
    int x0 = size.width, y0 = size.height, x1 = -1, y1 = -1;
    for (int y = 0; y < size.height; ++y)
      for (int x = 0; x < size.width; ++x) {
        const std::size_t k = static_cast<std::size_t>(y) * size.width + x;
        const bool in = bitmap[k] != 0;
        EXPECT_EQ(in, g.object_at(e, x, y) == o.id) << "mask vs label at " << x << "," << y;
        if (!in) continue;
        EXPECT_EQ(owner[k], 0) << "masks of two objects overlap at " << x << "," << y;
        owner[k] = 1;
        sx += x + 0.5, sy += y + 0.5, ++n;
        x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
      }
    ASSERT_EQ(n, o.area);
    EXPECT_NEAR(o.center_x, sx / n, 1e-6);
    EXPECT_NEAR(o.center_y, sy / n, 1e-6);
    EXPECT_EQ(o.bbox, (Box{x0, y0, x1 - x0 + 1, y1 - y0 + 1}));
    // The visible mask lies inside the whole shape's box.
    EXPECT_GE(o.bbox.x, o.shape_bbox.x);
    EXPECT_GE(o.bbox.y, o.shape_bbox.y);
    EXPECT_LE(o.bbox.x + o.bbox.width, o.shape_bbox.x + o.shape_bbox.width);
    EXPECT_LE(o.bbox.y + o.bbox.height, o.shape_bbox.y + o.shape_bbox.height);
  }
  // Every object pixel of the label map is in some mask.
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x)
      if (g.object_at(e, x, y) != 0) {
        ASSERT_TRUE(owner[static_cast<std::size_t>(y) * size.width + x]) << where << " pixel " << x << "," << y;
      }
}

TEST(SampleGenerator, MasksCentresAndBoxesAreExact) {
  for (const SampleSettings& base :
       {make_settings(20, 1), make_settings(12, 5, StereoLayout::kTabHalf), make_settings(12, 9, StereoLayout::kSbsHalf)}) {
    SampleSettings s = base;
    s.objects = 6;  // more overlaps
    s.cuts = 1;
    SampleGenerator g;
    ASSERT_TRUE(g.open(s).is_ok());
    FrameTruth truth;
    for (int t = 0; t < s.frames; ++t) {
      ASSERT_TRUE(g.render(t).is_ok());
      g.frame_truth(&truth);
      EXPECT_EQ(truth.frame, t);
      for (int e = 0; e < 2; ++e)
        check_eye_truth(g, truth.eyes[e], e, s.eye_size,
                        "seed " + std::to_string(s.seed) + " frame " + std::to_string(t) + " eye " + std::to_string(e));
      if (HasFatalFailure()) return;
    }
  }
}

// Left-eye object pixel (x, y) is the right-eye pixel (x - d, y): masks agree
// except where a nearer object or the frame edge hides one side, and luma
// agrees exactly wherever both eyes see the object.
TEST(SampleGenerator, EyesCorrespondByDisparity) {
  for (uint32_t seed : {1u, 2u, 3u, 4u}) {
    SampleSettings s = make_settings(45, seed);
    s.objects = 5;
    s.cuts = 1;
    SampleGenerator g;
    ASSERT_TRUE(g.open(s).is_ok());
    const int W = s.eye_size.width, H = s.eye_size.height;
    int64_t overlap = 0, union_px = 0, compared = 0, chroma_compared = 0;
    FrameTruth truth;
    for (int t = 0; t < s.frames; ++t) {
      ASSERT_TRUE(g.render(t).is_ok());
      g.frame_truth(&truth);
      const EyeCopy L = copy_eye(g, 0), R = copy_eye(g, 1);
      auto disparity_of = [&](int id) { return g.objects()[id - 1].disparity; };
      for (const TruthObject& obj : g.objects()) {
        if (obj.scene != truth.scene) continue;
        const int id = obj.id, d = obj.disparity;
        for (int y = 0; y < H; ++y)
          for (int x = 0; x < W; ++x) {
            // Pairs (x, y) left / (x - d, y) right with both inside the frame.
            const int xr = x - d;
            if (xr < 0) continue;
            const bool l = L.id(x, y) == id, r = R.id(xr, y) == id;
            if (l || r) ++union_px;
            if (l && r) {
              ++overlap, ++compared;
              ASSERT_EQ(L.Y(x, y), R.Y(xr, y)) << "seed " << seed << " frame " << t << " object " << id << " at " << x << "," << y;
            } else if (l) {
              const int other = R.id(xr, y);
              ASSERT_TRUE(other != 0 && disparity_of(other) >= d) << "right eye lost a pixel without an occluder";
            } else if (r) {
              const int other = L.id(x, y);
              ASSERT_TRUE(other != 0 && disparity_of(other) >= d) << "left eye lost a pixel without an occluder";
            }
          }
        // Chroma: with an even disparity the 2x2 chroma blocks line up, so a
        // block wholly inside the object matches exactly.
        if (d % 2 == 0) {
          for (int cy = 0; cy < H / 2; ++cy)
            for (int cx = d / 2; cx < W / 2; ++cx) {
              bool inside = true;
              for (int k = 0; k < 4 && inside; ++k) {
                const int x = 2 * cx + (k & 1), y = 2 * cy + (k >> 1);
                inside = L.id(x, y) == id && R.id(x - d, y) == id;
              }
              if (!inside) continue;
              ++chroma_compared;
              ASSERT_EQ(g.eye(0).row(1, cy)[cx], g.eye(1).row(1, cy)[cx - d / 2]);
              ASSERT_EQ(g.eye(0).row(2, cy)[cx], g.eye(1).row(2, cy)[cx - d / 2]);
            }
        }
      }
      // Background: disparity background_disparity(), exact too.
      const int db = g.background_disparity();
      for (int y = 0; y < H; ++y)
        for (int x = db; x < W; ++x)
          if (L.id(x, y) == 0 && R.id(x - db, y) == 0) {
            ASSERT_EQ(L.Y(x, y), R.Y(x - db, y)) << "background at " << x << "," << y;
          }
    }
    ASSERT_GT(union_px, 0);
    EXPECT_GE(static_cast<double>(overlap) / union_px, 0.95) << "seed " << seed;
    EXPECT_GT(compared, 10000);
    EXPECT_GT(chroma_compared, 0);
  }
}

TEST(SampleGenerator, DisparitiesAreNearerThanTheBackgroundAndScaleWithWidth) {
  for (int width : {320, 640, 1280}) {
    SampleSettings s = make_settings(2);
    s.eye_size = Size{width, width * 9 / 16};
    s.objects = 16;
    SampleGenerator g;
    ASSERT_TRUE(g.open(s).is_ok());
    const int db = g.background_disparity();
    EXPECT_EQ(db % 2, 0);
    EXPECT_EQ(db, 2 * std::lround(width / 640.0));
    for (const TruthObject& o : g.objects()) {
      EXPECT_GT(o.disparity, db);
      EXPECT_GE(o.disparity, std::max(db + 1, static_cast<int>(std::lround(6.0 * width / 640))));
      EXPECT_LE(o.disparity, std::max(static_cast<int>(std::lround(24.0 * width / 640)), db + 4));
      EXPECT_GE(o.size.height, s.eye_size.height / 10);
      EXPECT_LE(o.size.height, s.eye_size.height * 0.32);
    }
  }
}

// Half layouts store [1 3 3 1]/8 of the display eye along the squeezed axis.
TEST(SampleGenerator, HalfLayoutsSqueezeTheDisplayEye) {
  for (StereoLayout layout : {StereoLayout::kSbsHalf, StereoLayout::kTabHalf}) {
    SampleSettings s = make_settings(3, 4, layout);
    SampleGenerator g;
    ASSERT_TRUE(g.open(s).is_ok());
    ASSERT_TRUE(g.render(2).is_ok());
    EXPECT_EQ(g.packed_size(), (Size{640, 360}));
    const bool horizontal = layout == StereoLayout::kSbsHalf;
    for (int e = 0; e < 2; ++e) {
      const Image420& d = g.eye(e);
      const Image420& st = g.stored_eye(e);
      ASSERT_EQ(st.width(), horizontal ? 320 : 640);
      ASSERT_EQ(st.height(), horizontal ? 360 : 180);
      for (int p = 0; p < 3; ++p)
        for (int r = 0; r < st.plane_height(p); ++r)
          for (int c = 0; c < st.plane_width(p); ++c) {
            auto at = [&](int i) {
              if (horizontal) return static_cast<int>(d.row(p, r)[std::clamp(i, 0, d.plane_width(p) - 1)]);
              return static_cast<int>(d.row(p, std::clamp(i, 0, d.plane_height(p) - 1))[c]);
            };
            const int i = 2 * (horizontal ? c : r);
            const int want = (at(i - 1) + 3 * at(i) + 3 * at(i + 1) + at(i + 2) + 4) >> 3;
            ASSERT_EQ(st.row(p, r)[c], want) << "plane " << p << " at " << c << "," << r;
          }
      // And the packed frame holds the stored eyes.
      Image420 l, rt;
      l.allocate(st.width(), st.height());
      rt.allocate(st.width(), st.height());
      unpack_eyes(g.packed(), layout, l, rt);
      EXPECT_TRUE((e == 0 ? l : rt).same_pixels(st));
    }
  }
}

TEST(SampleGenerator, SameSeedSameFramesOtherSeedOtherFrames) {
  SampleSettings s = make_settings(20, 11);
  s.cuts = 2;
  s.pan_px_per_frame = -1.25;
  SampleSettings other = s;
  other.seed = 12;
  SampleGenerator a, b, c;
  ASSERT_TRUE(a.open(s).is_ok());
  ASSERT_TRUE(b.open(s).is_ok());
  ASSERT_TRUE(c.open(other).is_ok());
  FrameTruth ta, tb, tc;
  int differing = 0;
  for (int t = 0; t < s.frames; ++t) {
    ASSERT_TRUE(a.render(t).is_ok());
    ASSERT_TRUE(b.render(t).is_ok());
    ASSERT_TRUE(c.render(t).is_ok());
    EXPECT_TRUE(a.packed().same_pixels(b.packed())) << "frame " << t;
    a.frame_truth(&ta);
    b.frame_truth(&tb);
    c.frame_truth(&tc);
    EXPECT_EQ(ta, tb);
    if (!a.packed().same_pixels(c.packed())) ++differing;
  }
  EXPECT_EQ(differing, s.frames);
  EXPECT_EQ(a.objects(), b.objects());
  EXPECT_NE(a.objects(), c.objects());
}

TEST(SampleGenerator, RandomAccessEqualsSequentialRendering) {
  SampleSettings s = make_settings(24, 3);
  s.cuts = 3;
  s.pan_px_per_frame = 0.7;
  SampleGenerator seq, rnd;
  ASSERT_TRUE(seq.open(s).is_ok());
  ASSERT_TRUE(rnd.open(s).is_ok());
  std::vector<Image420> frames(s.frames);
  for (int t = 0; t < s.frames; ++t) {
    ASSERT_TRUE(seq.render(t).is_ok());
    frames[t].allocate(seq.packed().width(), seq.packed().height());
    paste(seq.packed(), frames[t], 0, 0);
  }
  for (int t : {23, 0, 17, 5, 6, 12, 11, 1}) {
    ASSERT_TRUE(rnd.render(t).is_ok());
    EXPECT_TRUE(rnd.packed().same_pixels(frames[t])) << "frame " << t;
  }
  EXPECT_FALSE(rnd.render(24).is_ok());
  EXPECT_FALSE(rnd.render(-1).is_ok());
}

double mean_abs_luma_diff(const EyeCopy& a, const EyeCopy& b) {
  double sum = 0;
  for (std::size_t i = 0; i < a.y.size(); ++i) sum += std::abs(a.y[i] - b.y[i]);
  return sum / static_cast<double>(a.y.size());
}

TEST(SampleGenerator, CutsStartNewScenesWithNewIds) {
  SampleSettings s = make_settings(30, 2);
  s.cuts = 2;
  s.objects = 4;
  SampleGenerator g;
  ASSERT_TRUE(g.open(s).is_ok());
  EXPECT_EQ(g.cuts(), (std::vector<int>{10, 20}));
  EXPECT_EQ(cut_frames(90, 3), (std::vector<int>{22, 45, 67}));
  EXPECT_EQ(cut_frames(5, 4), (std::vector<int>{1, 2, 3, 4}));
  ASSERT_EQ(g.objects().size(), 12u);
  for (std::size_t i = 0; i < g.objects().size(); ++i) {
    EXPECT_EQ(g.objects()[i].id, static_cast<int>(i) + 1);
    EXPECT_EQ(g.objects()[i].scene, static_cast<int>(i) / 4);
  }
  FrameTruth truth;
  EyeCopy previous;
  for (int t = 0; t < s.frames; ++t) {
    ASSERT_TRUE(g.render(t).is_ok());
    g.frame_truth(&truth);
    const int scene = t < 10 ? 0 : t < 20 ? 1 : 2;
    EXPECT_EQ(truth.scene, scene);
    EXPECT_EQ(g.scene_of(t), scene);
    for (int e = 0; e < 2; ++e)
      for (const EyeObject& o : truth.eyes[e].objects) {
        EXPECT_GT(o.id, scene * 4);
        EXPECT_LE(o.id, scene * 4 + 4);
      }
    EyeCopy now = copy_eye(g, 0);
    if (t > 0) {
      const double diff = mean_abs_luma_diff(previous, now);
      if (t == 10 || t == 20) {
        EXPECT_GT(diff, 8.0) << "a cut changes the picture, frame " << t;
      } else {
        EXPECT_LT(diff, 4.0) << "no cut, frame " << t;
      }
    }
    previous = std::move(now);
  }
}

TEST(SampleGenerator, BackgroundMovesByThePan) {
  for (double pan : {3.0, -2.0, 0.5}) {
    SampleSettings s = make_settings(6, 6);
    s.pan_px_per_frame = pan;
    SampleGenerator g;
    ASSERT_TRUE(g.open(s).is_ok());
    // 0.5 px per frame: two frames make one whole pixel.
    const int step = pan == 0.5 ? 2 : 1;
    const int shift = static_cast<int>(pan * step);
    for (int t = 0; t < s.frames; ++t) {
      EXPECT_EQ(g.camera_x(t), std::llround(pan * t * 256) / 256.0);
      EXPECT_NEAR(g.camera_x(t), pan * t, 1.0 / 512);
    }
    for (int t = 0; t + step < s.frames; ++t) {
      ASSERT_TRUE(g.render(t).is_ok());
      const EyeCopy a0 = copy_eye(g, 0), a1 = copy_eye(g, 1);
      ASSERT_TRUE(g.render(t + step).is_ok());
      const EyeCopy b0 = copy_eye(g, 0), b1 = copy_eye(g, 1);
      int64_t checked = 0;
      for (int e = 0; e < 2; ++e) {
        const EyeCopy& a = e == 0 ? a0 : a1;
        const EyeCopy& b = e == 0 ? b0 : b1;
        // Camera moves right by `shift`: content at x + shift moves to x.
        for (int y = 0; y < a.h; ++y)
          for (int x = 0; x < a.w; ++x) {
            const int xa = x + shift;
            if (xa < 0 || xa >= a.w || a.id(xa, y) != 0 || b.id(x, y) != 0) continue;
            ASSERT_EQ(b.Y(x, y), a.Y(xa, y)) << "pan " << pan << " frame " << t << " eye " << e << " at " << x << "," << y;
            ++checked;
          }
      }
      EXPECT_GT(checked, a0.w * a0.h);
    }
  }
  // Without a pan the background stays put, and a fractional pan moves it
  // by the interpolated amount (camera_x is the position used).
  SampleSettings s = make_settings(3);
  s.pan_px_per_frame = 0.3;
  SampleGenerator g;
  ASSERT_TRUE(g.open(s).is_ok());
  EXPECT_EQ(g.camera_x(2), std::llround(0.6 * 256) / 256.0);
}

TEST(SampleGenerator, SomeObjectsStayNearTheSides) {
  int left = 0, right = 0;
  for (uint32_t seed = 1; seed <= 8; ++seed) {
    SampleSettings s = make_settings(30, seed);
    SampleGenerator g;
    ASSERT_TRUE(g.open(s).is_ok());
    int edge_id = 0;
    std::string motion;
    for (const TruthObject& o : g.objects())
      if (o.motion != "roam") edge_id = o.id, motion = o.motion;
    ASSERT_NE(edge_id, 0) << "with 2+ objects one object keeps to a side";
    (motion == "edge-left" ? left : right)++;
    FrameTruth truth;
    for (int t = 0; t < s.frames; ++t) {
      ASSERT_TRUE(g.render(t).is_ok());
      g.frame_truth(&truth);
      const EyeObject* o = truth.eyes[0].find(edge_id);
      if (!o) continue;
      if (motion == "edge-left") {
        EXPECT_LT(o->center_x, 0.3 * s.eye_size.width) << "seed " << seed;
      } else {
        EXPECT_GT(o->center_x, 0.7 * s.eye_size.width) << "seed " << seed;
      }
    }
  }
  EXPECT_GT(left, 0);
  EXPECT_GT(right, 0);
}

TEST(SampleGenerator, ObjectsAreSalientAndOverlapSometimes) {
  // Objects are saturated; the background is muted.
  SampleSettings s = make_settings(90, 1);
  s.objects = 6;
  SampleGenerator g;
  ASSERT_TRUE(g.open(s).is_ok());
  double obj_sat = 0, bg_sat = 0;
  int64_t obj_n = 0, bg_n = 0;
  int occluded_frames = 0;
  FrameTruth truth;
  for (int t = 0; t < s.frames; t += 1) {
    ASSERT_TRUE(g.render(t).is_ok());
    g.frame_truth(&truth);
    for (const EyeObject& o : truth.eyes[0].objects) {
      const TruthObject* info = nullptr;
      for (const TruthObject& x : g.objects())
        if (x.id == o.id) info = &x;
      ASSERT_NE(info, nullptr);
      // Fewer visible pixels than the shape has inside the frame: occluded.
      const Box& b = o.shape_bbox;
      if (b.x >= 0 && b.y >= 0 && b.x + b.width <= s.eye_size.width && b.y + b.height <= s.eye_size.height &&
          o.bbox != b)
        ++occluded_frames;
    }
    if (t % 10 != 0) continue;
    const Image420& img = g.eye(0);
    for (int cy = 0; cy < img.plane_height(1); ++cy)
      for (int cx = 0; cx < img.plane_width(1); ++cx) {
        const double sat = std::hypot(img.row(1, cy)[cx] - 128.0, img.row(2, cy)[cx] - 128.0);
        bool all_obj = true, all_bg = true;
        for (int k = 0; k < 4; ++k) {
          const int id = g.object_at(0, 2 * cx + (k & 1), 2 * cy + (k >> 1));
          all_obj = all_obj && id != 0;
          all_bg = all_bg && id == 0;
        }
        if (all_obj) obj_sat += sat, ++obj_n;
        if (all_bg) bg_sat += sat, ++bg_n;
      }
  }
  ASSERT_GT(obj_n, 0);
  ASSERT_GT(bg_n, 0);
  EXPECT_GT(obj_sat / obj_n, 2.0 * (bg_sat / bg_n));
  EXPECT_GT(occluded_frames, 0) << "six objects over 90 frames should overlap at least once";
}

TEST(SampleGenerator, NoHeapAllocationAfterTheFirstFrame) {
  if (!SR_COUNTING_NEW) GTEST_SKIP() << "operator new belongs to the sanitizer";
  // The hook must see an allocation first, or the test proves nothing.
  g_allocations = 0;
  g_count_allocations = true;
  { std::vector<int> v(100); v[0] = 1; EXPECT_EQ(v[0], 1); }
  g_count_allocations = false;
  ASSERT_GT(g_allocations.load(), 0);

  SampleSettings s = make_settings(40, 3, StereoLayout::kSbsHalf);
  s.cuts = 2;
  s.objects = 16;
  s.pan_px_per_frame = 1.5;
  SampleGenerator g;
  ASSERT_TRUE(g.open(s).is_ok());
  std::vector<float> audio(2 * static_cast<std::size_t>(g.audio_frame_capacity()));
  ASSERT_TRUE(g.render(0).is_ok());
  g_allocations = 0;
  g_count_allocations = true;
  bool ok = true;
  for (int t = 1; t < s.frames; ++t) {
    ok = ok && g.render(t).is_ok();
    g.audio_samples(t, audio.data());
  }
  ok = ok && g.render(3).is_ok();  // going back to an earlier scene rebuilds in place
  g_count_allocations = false;
  EXPECT_TRUE(ok);
  EXPECT_EQ(g_allocations.load(), 0);
}

TEST(SampleGenerator, DefaultClipGeneratesQuickly) {
#if SR_SANITIZER_OWNS_MALLOC
  GTEST_SKIP() << "timing is meaningless under sanitizers";
#endif
  SampleGenerator g;
  ASSERT_TRUE(g.open(SampleSettings{}).is_ok());
  const auto start = std::chrono::steady_clock::now();
  for (int t = 0; t < 90; ++t) ASSERT_TRUE(g.render(t).is_ok());
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  // The budget is 1 s; the margin absorbs a loaded test machine.
  EXPECT_LT(seconds, 2.0);
  RecordProperty("render_seconds", std::to_string(seconds));
}

TEST(SampleGenerator, EdgeCaseSettings) {
  for (StereoLayout layout : {StereoLayout::kSbs, StereoLayout::kSbsHalf, StereoLayout::kTab, StereoLayout::kTabHalf}) {
    SampleSettings s = make_settings(4, 1, layout);
    // The smallest sizes: each stored eye at least 32x32.
    s.eye_size = Size{layout == StereoLayout::kSbsHalf ? 64 : 32, layout == StereoLayout::kTabHalf ? 64 : 32};
    s.objects = 16;
    s.cuts = 3;
    SampleGenerator g;
    ASSERT_TRUE(g.open(s).is_ok()) << stereo_layout_name(layout);
    FrameTruth truth;
    for (int t = 0; t < 4; ++t) {
      ASSERT_TRUE(g.render(t).is_ok());
      g.frame_truth(&truth);
      for (int e = 0; e < 2; ++e) check_eye_truth(g, truth.eyes[e], e, s.eye_size, "smallest");
    }
  }
  SampleSettings none = make_settings(3);
  none.objects = 0;
  SampleGenerator g;
  ASSERT_TRUE(g.open(none).is_ok());
  ASSERT_TRUE(g.render(1).is_ok());
  FrameTruth truth;
  g.frame_truth(&truth);
  EXPECT_TRUE(g.objects().empty());
  EXPECT_TRUE(truth.eyes[0].objects.empty());
  EXPECT_TRUE(truth.eyes[1].objects.empty());
}

TEST(SampleGenerator, ValidationAndFrameRates) {
  EXPECT_TRUE(validate(SampleSettings{}).is_ok());
  auto rejects = [](auto change) {
    SampleSettings s;
    change(s);
    const Status st = validate(s);
    return st.code() == StatusCode::kInvalidArgument && !st.message().empty() && st.message().find('\n') == std::string::npos;
  };
  EXPECT_TRUE(rejects([](SampleSettings& s) { s.eye_size = {30, 360}; }));
  EXPECT_TRUE(rejects([](SampleSettings& s) { s.eye_size = {641, 360}; }));
  EXPECT_TRUE(rejects([](SampleSettings& s) { s.eye_size = {640, 33}; }));
  EXPECT_TRUE(rejects([](SampleSettings& s) { s.eye_size = {642, 360}, s.layout = StereoLayout::kSbsHalf; }));
  EXPECT_TRUE(rejects([](SampleSettings& s) { s.eye_size = {640, 362}, s.layout = StereoLayout::kTabHalf; }));
  EXPECT_TRUE(rejects([](SampleSettings& s) { s.eye_size = {60, 360}, s.layout = StereoLayout::kSbsHalf; }));
  EXPECT_TRUE(rejects([](SampleSettings& s) { s.eye_size = {640, 60}, s.layout = StereoLayout::kTabHalf; }));
  EXPECT_TRUE(rejects([](SampleSettings& s) { s.layout = StereoLayout::kMono; }));
  EXPECT_TRUE(rejects([](SampleSettings& s) { s.frames = 0; }));
  EXPECT_TRUE(rejects([](SampleSettings& s) { s.objects = -1; }));
  EXPECT_TRUE(rejects([](SampleSettings& s) { s.objects = 17; }));
  EXPECT_TRUE(rejects([](SampleSettings& s) { s.cuts = 90; }));
  EXPECT_TRUE(rejects([](SampleSettings& s) { s.cuts = -1; }));
  EXPECT_TRUE(rejects([](SampleSettings& s) { s.pan_px_per_frame = NAN; }));

  struct Case {
    const char* text;
    Rational want;
  };
  for (const Case& c : {Case{"30", {30, 1}}, Case{"29.97", {30000, 1001}}, Case{"23.976", {24000, 1001}},
                        Case{"23.98", {24000, 1001}}, Case{"59.94", {60000, 1001}}, Case{"25", {25, 1}},
                        Case{"12.5", {25, 2}}, Case{"24.0", {24, 1}}, Case{"30000/1001", {30000, 1001}},
                        Case{"50/2", {25, 1}}}) {
    Rational r;
    ASSERT_TRUE(parse_frame_rate(c.text, &r).is_ok()) << c.text;
    EXPECT_EQ(r, c.want) << c.text;
  }
  for (const char* bad : {"", "abc", "0", "-30", "30/0", "1/2", "2000", "30.", ".5", "30fps", "1e2"}) {
    Rational r;
    EXPECT_FALSE(parse_frame_rate(bad, &r).is_ok()) << bad;
  }
}

TEST(SampleGenerator, AudioMatchesTheVideoDuration) {
  for (Rational fps : {Rational{30, 1}, Rational{30000, 1001}, Rational{24000, 1001}, Rational{25, 2}}) {
    SampleSettings s = make_settings(90);
    s.frame_rate = fps;
    SampleGenerator g;
    ASSERT_TRUE(g.open(s).is_ok());
    std::vector<float> buf(2 * static_cast<std::size_t>(g.audio_frame_capacity()));
    int64_t total = 0;
    for (int t = 0; t < s.frames; ++t) {
      const int n = g.audio_samples(t, buf.data());
      ASSERT_LE(n, g.audio_frame_capacity());
      for (int i = 0; i < n; i += 97) {
        const double want = 0.2 * std::sin(2 * std::numbers::pi * 440.0 * static_cast<double>(total + i) / kAudioRate);
        ASSERT_NEAR(buf[2 * i], want, 1e-6);
        ASSERT_EQ(buf[2 * i], buf[2 * i + 1]);
      }
      total += n;
    }
    EXPECT_EQ(total, static_cast<int64_t>(90) * kAudioRate * fps.den / fps.num);
  }
}

TEST(Truth, SaveLoadRoundTripAndErrors) {
  SampleSettings s = make_settings(5, 8);
  s.cuts = 1;
  s.pan_px_per_frame = 0.3;
  SampleGenerator g;
  ASSERT_TRUE(g.open(s).is_ok());
  TruthFile truth = g.truth_header();
  truth.per_frame.resize(s.frames);
  for (int t = 0; t < s.frames; ++t) {
    ASSERT_TRUE(g.render(t).is_ok());
    g.frame_truth(&truth.per_frame[t]);
  }
  const std::string dir = scratch_dir();
  const std::string path = dir + "/t.json";
  ASSERT_TRUE(save_truth(truth, path).is_ok());
  EXPECT_FALSE(test::file_exists(path + ".partial"));
  TruthFile back;
  const Status st = load_truth(path, &back);
  ASSERT_TRUE(st.is_ok()) << st.message();
  EXPECT_EQ(back, truth);
  EXPECT_EQ(truth_to_json(back), test::read_file(path));

  TruthFile dummy;
  EXPECT_EQ(load_truth(dir + "/missing.json", &dummy).code(), StatusCode::kIoError);
  EXPECT_EQ(parse_truth("{", &dummy).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(parse_truth(R"({"format":"other","version":1})", &dummy).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(parse_truth(R"({"format":"stereoretarget-truth","version":2})", &dummy).code(), StatusCode::kUnsupported);
  std::string broken = test::read_file(path);
  broken.replace(broken.find("\"mask_rle\""), 10, "\"mask_xxx\"");
  const Status b = parse_truth(broken, &dummy);
  EXPECT_EQ(b.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(b.message().find("mask_rle"), std::string::npos) << b.message();
}

TEST(Truth, DecodeMaskClipsToTheSize) {
  const std::vector<uint8_t> m = decode_mask({{0, 1, 2}, {1, -1, 2}, {1, 3, 5}, {2, 0, 1}, {-1, 0, 3}}, Size{4, 2});
  EXPECT_EQ(m, (std::vector<uint8_t>{0, 1, 1, 0, 1, 0, 0, 1}));
}

// ---------------------------------------------------------------------------
// The program.

struct Y4m {
  int width = 0, height = 0;
  std::string rate;
  std::vector<std::string> frames;  // raw I420 planes
};
bool parse_y4m(const std::string& data, Y4m* out) {
  const auto eol = data.find('\n');
  if (data.rfind("YUV4MPEG2 ", 0) != 0 || eol == std::string::npos) return false;
  std::istringstream header(data.substr(10, eol - 10));
  std::string tok;
  while (header >> tok) {
    if (tok[0] == 'W') out->width = std::stoi(tok.substr(1));
    if (tok[0] == 'H') out->height = std::stoi(tok.substr(1));
    if (tok[0] == 'F') out->rate = tok.substr(1);
    if (tok[0] == 'C' && tok.rfind("C420", 0) != 0) return false;
  }
  const std::size_t frame_bytes = static_cast<std::size_t>(out->width) * out->height * 3 / 2;
  std::size_t pos = eol + 1;
  while (pos < data.size()) {
    const auto fe = data.find('\n', pos);
    if (data.compare(pos, 5, "FRAME") != 0 || fe == std::string::npos || fe + 1 + frame_bytes > data.size()) return false;
    out->frames.push_back(data.substr(fe + 1, frame_bytes));
    pos = fe + 1 + frame_bytes;
  }
  return true;
}
bool same_as_image(const std::string& raw, const Image420& img) {
  std::size_t off = 0;
  for (int p = 0; p < 3; ++p)
    for (int r = 0; r < img.plane_height(p); ++r) {
      if (raw.compare(off, img.plane_width(p), reinterpret_cast<const char*>(img.row(p, r)), img.plane_width(p)) != 0)
        return false;
      off += img.plane_width(p);
    }
  return true;
}

std::string sample_cmd(const std::string& args) { return "'" + bin("stereoretarget-sample") + "' " + args; }

TEST(SampleProgram, Y4mAndTruthMatchTheLibrary) {
  const std::string dir = scratch_dir();
  const auto r = run(sample_cmd("-o " + dir + "/c.y4m --truth " + dir + "/c.json --seed 5 --frames 12 --cuts 1 --pan 1.5"));
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_EQ(r.stdout_text, "");
  EXPECT_EQ(r.stderr_text, "wrote " + dir + "/c.y4m (12 frames, 640x360 per eye, sbs) and " + dir + "/c.json\n");
  EXPECT_FALSE(test::file_exists(dir + "/c.y4m.partial"));
  EXPECT_FALSE(test::file_exists(dir + "/c.json.partial"));
  Y4m y4m;
  ASSERT_TRUE(parse_y4m(test::read_file(dir + "/c.y4m"), &y4m));
  EXPECT_EQ(y4m.width, 1280);
  EXPECT_EQ(y4m.height, 360);
  EXPECT_EQ(y4m.rate, "30:1");
  ASSERT_EQ(y4m.frames.size(), 12u);
  TruthFile truth;
  const Status st = load_truth(dir + "/c.json", &truth);
  ASSERT_TRUE(st.is_ok()) << st.message();

  SampleSettings s = make_settings(12, 5);
  s.cuts = 1;
  s.pan_px_per_frame = 1.5;
  SampleGenerator g;
  ASSERT_TRUE(g.open(s).is_ok());
  TruthFile want = g.truth_header();
  want.per_frame.resize(12);
  for (int t = 0; t < 12; ++t) {
    ASSERT_TRUE(g.render(t).is_ok());
    EXPECT_TRUE(same_as_image(y4m.frames[t], g.packed())) << "frame " << t;
    g.frame_truth(&want.per_frame[t]);
  }
  EXPECT_EQ(truth, want);
  EXPECT_EQ(truth.format, "stereoretarget-truth");
  EXPECT_EQ(truth.version, 1);
  EXPECT_EQ(truth.eye_size, (Size{640, 360}));
  EXPECT_EQ(truth.cuts, (std::vector<int>{6}));
  EXPECT_EQ(truth.per_frame[4].camera_x, 6.0);
}

// Through the file: left luma at (x, y) equals right luma at (x - d, y) for
// every pixel both eyes show of an object (full layouts are lossless in y4m).
TEST(SampleProgram, FileEyesCorrespondExactlyInLuma) {
  for (const char* layout : {"sbs", "tab"}) {
    const std::string dir = scratch_dir();
    const auto r = run(sample_cmd(std::string("-o ") + dir + "/c.y4m --truth " + dir + "/c.json --frames 8 --objects 5 --seed 3 --layout " + layout));
    ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
    Y4m y4m;
    ASSERT_TRUE(parse_y4m(test::read_file(dir + "/c.y4m"), &y4m));
    TruthFile truth;
    ASSERT_TRUE(load_truth(dir + "/c.json", &truth).is_ok());
    const int W = truth.eye_size.width, H = truth.eye_size.height;
    const bool sbs = std::string(layout) == "sbs";
    EXPECT_EQ(y4m.width, sbs ? 2 * W : W);
    EXPECT_EQ(y4m.height, sbs ? H : 2 * H);
    int64_t compared = 0;
    for (const FrameTruth& f : truth.per_frame) {
      const std::string& raw = y4m.frames[f.frame];
      auto luma = [&](int e, int x, int y) {
        const int px = sbs ? x + e * W : x, py = sbs ? y : y + e * H;
        return static_cast<uint8_t>(raw[static_cast<std::size_t>(py) * y4m.width + px]);
      };
      for (const EyeObject& lo : f.eyes[0].objects) {
        const EyeObject* ro = f.eyes[1].find(lo.id);
        if (!ro) continue;
        const std::vector<uint8_t> lm = decode_mask(lo.runs, truth.eye_size), rm = decode_mask(ro->runs, truth.eye_size);
        for (int y = 0; y < H; ++y)
          for (int x = lo.disparity; x < W; ++x) {
            if (!lm[y * W + x] || !rm[y * W + x - lo.disparity]) continue;
            ASSERT_EQ(luma(0, x, y), luma(1, x - lo.disparity, y)) << layout << " frame " << f.frame << " id " << lo.id;
            ++compared;
          }
      }
    }
    EXPECT_GT(compared, 5000);
  }
}

TEST(SampleProgram, SameSeedSameBytes) {
  const std::string dir = scratch_dir();
  const std::string common = " --frames 20 --cuts 1 --pan -0.75 --objects 4";
  for (const char* ext : {"y4m", "mkv"}) {
    for (int i = 0; i < 2; ++i) {
      const auto r = run(sample_cmd("-o " + dir + "/" + std::to_string(i) + "." + ext + " --truth " + dir + "/" +
                                    std::to_string(i) + "." + ext + ".json --seed 9" + common));
      ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
    }
    const std::string a = test::read_file(dir + "/0." + ext), b = test::read_file(dir + "/1." + ext);
    ASSERT_FALSE(a.empty());
    EXPECT_TRUE(a == b) << ext << " files of the same seed differ (an encoder or muxer without bitexact flags?)";
    EXPECT_EQ(test::read_file(dir + "/0." + ext + ".json"), test::read_file(dir + "/1." + ext + ".json"));
  }
  const auto r = run(sample_cmd("-o " + dir + "/other.y4m --truth " + dir + "/other.json --seed 10" + common));
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_NE(test::read_file(dir + "/other.y4m"), test::read_file(dir + "/0.y4m"));
  EXPECT_NE(test::read_file(dir + "/other.json"), test::read_file(dir + "/0.y4m.json"));
}

TEST(SampleProgram, CutsAndPanInTheTruth) {
  const std::string dir = scratch_dir();
  const auto r = run(sample_cmd("-o " + dir + "/c.y4m --truth " + dir + "/c.json --frames 30 --cuts 2 --objects 2 --pan 2.5 --size 320x180"));
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  TruthFile t;
  ASSERT_TRUE(load_truth(dir + "/c.json", &t).is_ok());
  EXPECT_EQ(t.cuts, (std::vector<int>{10, 20}));
  EXPECT_EQ(t.pan_px_per_frame, 2.5);
  ASSERT_EQ(t.objects.size(), 6u);
  ASSERT_EQ(t.per_frame.size(), 30u);
  for (const FrameTruth& f : t.per_frame) {
    EXPECT_EQ(f.scene, f.frame / 10);
    EXPECT_EQ(f.camera_x, 2.5 * f.frame);
    for (const EyeObject& o : f.eyes[0].objects) {
      const TruthObject* info = t.object(o.id);
      ASSERT_NE(info, nullptr);
      EXPECT_EQ(info->scene, f.scene);
      EXPECT_EQ(info->disparity, o.disparity);
    }
  }
}

TEST(SampleProgram, LayoutsGiveThePackedSizes) {
  struct Case {
    const char* layout;
    int w, h;
  };
  const std::string dir = scratch_dir();
  for (const Case& c : {Case{"sbs", 1280, 360}, Case{"sbs-half", 640, 360}, Case{"tab", 640, 720}, Case{"tab-half", 640, 360}}) {
    const auto r = run(sample_cmd(std::string("-o ") + dir + "/c.y4m --truth " + dir + "/c.json --frames 2 --layout " + c.layout));
    ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
    Y4m y4m;
    ASSERT_TRUE(parse_y4m(test::read_file(dir + "/c.y4m"), &y4m));
    EXPECT_EQ(y4m.width, c.w) << c.layout;
    EXPECT_EQ(y4m.height, c.h) << c.layout;
    TruthFile t;
    ASSERT_TRUE(load_truth(dir + "/c.json", &t).is_ok());
    EXPECT_STREQ(stereo_layout_name(t.layout), c.layout);
    EXPECT_EQ(t.eye_size, (Size{640, 360}));
  }
}

TEST(SampleProgram, FrameRateForms) {
  struct Case {
    const char* arg;
    int num, den;
    const char* y4m_rate;
  };
  const std::string dir = scratch_dir();
  for (const Case& c : {Case{"29.97", 30000, 1001, "30000:1001"}, Case{"23.976", 24000, 1001, "24000:1001"},
                        Case{"25", 25, 1, "25:1"}, Case{"12.5", 25, 2, "25:2"}}) {
    const auto r = run(sample_cmd(std::string("-o ") + dir + "/c.y4m --truth " + dir + "/c.json --frames 2 --size 64x64 --fps " + c.arg));
    ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
    TruthFile t;
    ASSERT_TRUE(load_truth(dir + "/c.json", &t).is_ok());
    EXPECT_EQ(t.fps, (Rational{c.num, c.den})) << c.arg;
    Y4m y4m;
    ASSERT_TRUE(parse_y4m(test::read_file(dir + "/c.y4m"), &y4m));
    EXPECT_EQ(y4m.rate, c.y4m_rate) << c.arg;
  }
}

TEST(SampleProgram, AudioGivesAnAudioStreamOfTheVideoLength) {
  const std::string dir = scratch_dir();
  const std::string out = dir + "/a.mkv";
  const auto r = run(sample_cmd("-o " + out + " --truth " + dir + "/a.json --audio --frames 90 --fps 29.97"));
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const std::string text = test::ffprobe_json(out);
  ASSERT_FALSE(text.empty());
  const nlohmann::json probe = nlohmann::json::parse(text);
  const nlohmann::json* audio = nullptr;
  const nlohmann::json* video = nullptr;
  for (const auto& st : probe["streams"]) {
    if (st.value("codec_type", "") == "audio") audio = &st;
    if (st.value("codec_type", "") == "video") video = &st;
  }
  ASSERT_NE(video, nullptr);
  ASSERT_NE(audio, nullptr) << text;
  EXPECT_EQ(std::stoi(audio->value("sample_rate", "0")), 48000);
  EXPECT_EQ(audio->value("channels", 0), 2);
  EXPECT_EQ(std::stoll(video->value("nb_read_frames", "0")), 90);
  // 90 frames at 30000/1001 fps last 3.003 s; the container reports the end
  // of the longer stream, within an encoder frame of padding.
  const double duration = std::stod(probe["format"].value("duration", "0"));
  EXPECT_NEAR(duration, 3.003, 0.05);
}

TEST(SampleProgram, BadOptionsExitTwoWithOneLine) {
  const std::string dir = scratch_dir();
  const std::string ok = "-o " + dir + "/x.y4m --truth " + dir + "/x.json";
  for (const std::string& args :
       {std::string("--truth ") + dir + "/x.json", "-o " + dir + "/x.y4m", ok + " --size 640", ok + " --size 640x",
        ok + " --size axb", ok + " --size 30x360", ok + " --size 641x360", ok + " --size 640x361",
        ok + " --frames 0", ok + " --frames x", ok + " --layout mono", ok + " --layout side",
        ok + " --objects -1", ok + " --objects 17", ok + " --cuts 90", ok + " --cuts 5 --frames 5",
        ok + " --fps 0", ok + " --fps abc", ok + " --pan x", ok + " --seed -1", ok + " --bogus", ok + " --frames",
        ok + " --size 642x360 --layout sbs-half", ok + " --audio"}) {
    const auto r = run(sample_cmd(args));
    EXPECT_EQ(r.exit_code, 2) << args;
    EXPECT_EQ(r.stderr_text.rfind("stereoretarget-sample: error: ", 0), 0u) << args << ": " << r.stderr_text;
    ASSERT_FALSE(r.stderr_text.empty());
    EXPECT_EQ(r.stderr_text.find('\n'), r.stderr_text.size() - 1) << "one line: " << r.stderr_text;
    EXPECT_FALSE(test::file_exists(dir + "/x.y4m")) << args;
    EXPECT_FALSE(test::file_exists(dir + "/x.json")) << args;
  }
  const auto help = run(sample_cmd("--help"));
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.stdout_text.find("--truth"), std::string::npos);
}

}  // namespace
}  // namespace sr::sample
