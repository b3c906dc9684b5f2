// The evaluation's metrics on hand-made cases with known answers, and one
// end-to-end run of stereoretarget-eval (docs/EVAL.md).
#include <gtest/gtest.h>

#include <cmath>

#include <nlohmann/json.hpp>

#include "runtime/methods.h"
#include "tests/test_support.h"
#include "tools/eval/features.h"
#include "tools/eval/metrics.h"

namespace sr::eval {
namespace {

WarpMesh grid(Size src, int cols = 32, int rows = 18) {
  WarpMesh m;
  m.allocate(cols, rows);
  set_regular_source_grid(src, &m);
  m.output = m.source;
  m.crop = CropWindow{0, 0, src.width, src.height};
  return m;
}

TEST(Eval, MapToOutputInvertsAffineMeshes) {
  WarpMesh m = grid({640, 360});
  for (Vec2f& v : m.output) v = Vec2f{v.x * 0.75f + 3, v.y + 2};
  m.crop.x = 3;
  const auto q = map_to_output(m, Point{100.25, 200.5});
  ASSERT_TRUE(q);
  EXPECT_NEAR(q->x, 75.1875, 1e-4);
  EXPECT_NEAR(q->y, 202.5, 1e-4);
  EXPECT_FALSE(map_to_output(m, Point{-1, 5}));
}

TEST(Eval, PureTranslationGivesCcefTOne) {
  WarpMesh m = grid({640, 360});
  for (Vec2f& v : m.output) v = Vec2f{v.x - 40, v.y + 5};
  Trajectory t;
  for (int f = 0; f < 20; ++f) {
    const Point p{100 + 7.0 * f, 180 + 20 * std::sin(f * 0.3)};
    t.frames.push_back(f);
    t.source.push_back(p);
    t.mapped.push_back(*map_to_output(m, p));
  }
  Trajectory u = t;
  for (Point& p : u.source) p.x += 200;
  for (std::size_t i = 0; i < u.source.size(); ++i) u.mapped[i] = *map_to_output(m, u.source[i]);
  const auto c = ccef_t({t, u});
  ASSERT_TRUE(c);
  EXPECT_NEAR(*c, 1.0, 1e-9);
  const auto j = jitter({t, u}, 1, 1);
  ASSERT_TRUE(j);
  EXPECT_NEAR(*j, 0.0, 1e-4);
}

TEST(Eval, ShakingWarpHasPositiveJitterAndLowerCcefT) {
  Trajectory t;
  for (int f = 0; f < 30; ++f) {
    t.frames.push_back(f);
    t.source.push_back(Point{100.0 + 3 * f, 100});
    t.mapped.push_back(Point{100.0 + 3 * f + (f % 2 ? 4 : -4), 100});
  }
  EXPECT_NEAR(*jitter({t}, 1, 1), 16.0 * 28 / 28, 1e-9);  // |±4 - 2(∓4) ±4| = 16 at every interior node
  EXPECT_LT(*ccef_t({t}), 0.99);
}

TEST(Eval, UniformSqueezeHasKnownShapeDistortion) {
  // 16:9 -> 4:3 linear: x by 0.75, y by 1: 1 - s_min / s_max = 1 - 0.75 = 0.25.
  WarpMesh m;
  int cols = 0, rows = 0;
  default_grid({640, 360}, &cols, &rows);
  m.allocate(cols, rows);
  make_baseline_mesh(Method::kLinear, {640, 360}, {480, 360}, &m);
  std::vector<float> w(640 * 360, 0.0f);
  for (int y = 100; y < 200; ++y)
    for (int x = 50; x < 600; ++x) w[y * 640 + x] = 1;
  SalientAccumulator acc;
  accumulate_salient(m, {640, 360}, w, &acc);
  EXPECT_NEAR(*acc.shape_distortion(), 0.25, 1e-6);
  EXPECT_NEAR(*acc.salient_kept(), 1.0, 1e-12);
  // A rotation with uniform scale is a similarity.
  const double a = 0.3, s = 1.7, rot[4] = {s * std::cos(a), -s * std::sin(a), s * std::sin(a), s * std::cos(a)};
  EXPECT_NEAR(similarity_departure(rot), 0.0, 1e-12);
  const double shear[4] = {1, 1, 0, 1};  // singular values phi and 1/phi
  EXPECT_NEAR(similarity_departure(shear), 1 - 1 / ((1 + std::sqrt(5.0)) / 2 * (1 + std::sqrt(5.0)) / 2), 1e-12);
}

TEST(Eval, CropCuttingHalfAnObjectKeepsHalf) {
  // Crop 640 -> 480 at the centre (the crop method's mesh); an object from
  // x = 40 to 120 is cut at x = 80 (the crop's left edge).
  WarpMesh m;
  int cols = 0, rows = 0;
  default_grid({640, 360}, &cols, &rows);
  m.allocate(cols, rows);
  make_baseline_mesh(Method::kCrop, {640, 360}, {480, 360}, &m);
  ASSERT_NEAR(m.crop.x, 80, 1e-6);
  std::vector<float> w(640 * 360, 0.0f);
  for (int y = 150; y < 210; ++y)
    for (int x = 40; x < 120; ++x) w[y * 640 + x] = 1;
  SalientAccumulator acc;
  accumulate_salient(m, {640, 360}, w, &acc);
  EXPECT_NEAR(*acc.salient_kept(), 0.5, 1e-12);
  EXPECT_NEAR(*acc.shape_distortion(), 0.0, 1e-6);
}

TEST(Eval, VerticalShiftOfOneEyeIsThatVerticalDisparity) {
  const Size src{640, 360};
  WarpMesh left = grid(src), right = grid(src);
  const double v = 1.5;
  for (Vec2f& p : right.output) p.y += static_cast<float>(v);
  std::vector<Correspondence> cs;
  for (int i = 0; i < 50; ++i) {
    const Point l{30.0 + 11 * i, 20.0 + 6 * i}, r{l.x - (4 + i % 7), l.y};
    cs.push_back(Correspondence{l, r, *map_to_output(left, l), *map_to_output(right, r)});
  }
  const VerticalDisparity vd = vertical_disparity(cs, 1.0);
  EXPECT_NEAR(vd.max, v, 1e-4);
  EXPECT_NEAR(vd.mean, v, 1e-4);
  EXPECT_NEAR(*ccef_d(cs), 1.0, 1e-9);  // horizontal disparities untouched
}

TEST(Eval, CorrelationNeedsVariance) {
  EXPECT_FALSE(correlation({1, 1, 1}, {1, 2, 3}));
  EXPECT_NEAR(*correlation({1, 2, 3}, {-2, -4, -6}), -1.0, 1e-12);
}

Gray textured(int w, int h, double shift_x, double shift_y) {
  Gray g;
  g.width = w, g.height = h;
  g.v.resize(static_cast<std::size_t>(w) * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double u = x - shift_x, t = y - shift_y;
      g.v[static_cast<std::size_t>(y) * w + x] =
          static_cast<float>(128 + 50 * std::sin(u * 0.21) * std::cos(t * 0.17) + 30 * std::sin((u + 2 * t) * 0.09));
    }
  return g;
}

TEST(Eval, KltFollowsAKnownShift) {
  const Gray a = textured(160, 120, 0, 0), b = textured(160, 120, 2.5, -1.25);
  const std::vector<Point> pts = detect_corners(a, 20, 0.05, 10);
  ASSERT_GE(pts.size(), 5u);
  std::vector<Point> out;
  std::vector<bool> ok;
  track_points(a, b, pts, &out, &ok);
  int good = 0;
  for (std::size_t i = 0; i < pts.size(); ++i)
    if (ok[i]) {
      EXPECT_NEAR(out[i].x - pts[i].x, 2.5, 0.1);
      EXPECT_NEAR(out[i].y - pts[i].y, -1.25, 0.1);
      ++good;
    }
  EXPECT_GE(good, 5);
}

TEST(Eval, BlockMatcherFindsADisparity) {
  const Gray l = textured(200, 100, 0, 0), r = textured(200, 100, -9, 0);  // right = left shifted by -9
  Point q;
  ASSERT_TRUE(match_right(l, r, Point{100.5, 50.5}, &q));
  EXPECT_NEAR(100.5 - q.x, 9.0, 0.2);
  EXPECT_NEAR(q.y, 50.5, 1e-12);
}

TEST(Eval, EndToEndAllMethods) {
  const std::string dir = test::scratch_dir();
  const std::string clip = dir + "/clip.y4m", truth = dir + "/truth.json";
  ASSERT_EQ(test::run(test::bin("stereoretarget-sample") + " -o " + clip + " --size 320x180 --frames 24 --truth " +
                      truth)
                .exit_code,
            0);
  const test::CommandResult r =
      test::run(test::bin("stereoretarget-eval") + " -i " + clip + " --in-layout sbs --truth " + truth +
                " --aspect 4:3 --json " + dir + "/out.json --markdown " + dir + "/out.md --plots " + dir + "/plots");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const nlohmann::json j = nlohmann::json::parse(test::read_file(dir + "/out.json"));
  EXPECT_EQ(j["clip"], "clip");
  for (const char* m : {"floating", "fixed", "linear", "crop", "letterbox", "nonlinear", "widezoom"}) {
    ASSERT_TRUE(j["methods"].contains(m)) << m;
    for (const char* k : {"ccef_t", "ccef_d", "shape_distortion", "salient_kept", "vertical_disparity_max",
                          "vertical_disparity_mean", "jitter", "uncovered_pixels"}) {
      ASSERT_TRUE(j["methods"][m].contains(k)) << m << " " << k;
      EXPECT_TRUE(j["methods"][m][k].is_number()) << m << " " << k;
    }
    if (std::string(m) != "letterbox") {
      EXPECT_EQ(j["methods"][m]["uncovered_pixels"], 0) << m;
    }
  }
  EXPECT_GT(j["methods"]["letterbox"]["uncovered_pixels"].get<int64_t>(), 0);
  EXPECT_NEAR(j["methods"]["linear"]["shape_distortion"].get<double>(), 0.25, 1e-4);
  EXPECT_NEAR(j["methods"]["linear"]["salient_kept"].get<double>(), 1.0, 1e-9);
  EXPECT_LT(j["methods"]["crop"]["salient_kept"].get<double>(), 1.0);
  EXPECT_TRUE(test::file_exists(dir + "/out.md"));
  EXPECT_TRUE(test::file_exists(dir + "/plots/frames.png"));
  EXPECT_TRUE(test::file_exists(dir + "/plots/trajectories_floating.png"));
}

}  // namespace
}  // namespace sr::eval
