// The evaluation's metrics on hand-made cases with known answers, and one
// end-to-end run of stereoretarget-eval (docs/EVAL.md).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "runtime/methods.h"
#include "runtime/warp_export.h"
#include "tests/test_support.h"
#include "tools/eval/features.h"
#include "tools/eval/metrics.h"
#include "tools/sample/truth.h"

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

// Writes one frame of `m` for both eyes with the export's own writer, with
// `significance` (cols*rows) on both eyes, and reads it back.
WarpFile export_and_load(const std::string& path, const WarpMesh& m, Size src, Size out,
                         const std::vector<float>& significance) {
  WarpExporter ex;
  EXPECT_TRUE(ex.open(path, "test", src, out, m.cols, m.rows, 2).is_ok());
  sr_mesh meshes[2];
  for (sr_mesh& s : meshes) {
    s.cols = m.cols;
    s.rows = m.rows;
    s.source = reinterpret_cast<const sr_vertex*>(m.source.data());
    s.output = reinterpret_cast<const sr_vertex*>(m.output.data());
    s.crop_x = m.crop.x;
    s.crop_y = m.crop.y;
    s.crop_width = m.crop.width;
    s.crop_height = m.crop.height;
  }
  const int source_eye[2] = {0, 1};
  const float* sig[2] = {significance.data(), significance.data()};
  EXPECT_TRUE(ex.write_frame(0, 0, meshes, source_eye, 2, sig).is_ok());
  EXPECT_TRUE(ex.close().is_ok());
  WarpFile wf;
  const Status st = load_warp_file(path, &wf);
  EXPECT_TRUE(st.is_ok()) << st.message();
  return wf;
}

// One quad (column 3, row 9 of 32x18 at 640x360: x in [60, 80)) at w = 1,
// the rest at the floor 0.1.
std::vector<float> one_significant_quad() {
  std::vector<float> q(32 * 18, 0.1f);
  q[9 * 32 + 3] = 1.0f;
  return q;
}

TEST(Eval, SignificanceWeightsFollowTheQuads) {
  std::vector<float> q = one_significant_quad();
  q[0] = 0.55f;  // (0.55 - 0.1) / 0.9 = 0.5
  const std::vector<float> w = significance_weights(q, 32, 18, {640, 360});
  ASSERT_EQ(w.size(), 640u * 360u);
  double total = 0;
  for (float v : w) total += v;
  EXPECT_NEAR(total, 20 * 20 * 1.0 + 20 * 20 * 0.5, 1e-3);  // 20x20 pixels per quad
  EXPECT_EQ(w[180 * 640 + 60], 1.0f);   // row 9 spans y in [180, 200)
  EXPECT_EQ(w[199 * 640 + 79], 1.0f);
  EXPECT_EQ(w[180 * 640 + 80], 0.0f);   // the floor weighs nothing
  EXPECT_EQ(w[179 * 640 + 60], 0.0f);
  EXPECT_NEAR(w[0], 0.5f, 1e-6);
  // Every quad at the floor: a degenerate significance, no weight at all.
  EXPECT_TRUE(significance_weights(std::vector<float>(32 * 18, 0.1f), 32, 18, {640, 360}).empty());
  // A wrong count is no significance either.
  EXPECT_TRUE(significance_weights(q, 32, 17, {640, 360}).empty());
}

TEST(Eval, ExportedSignificanceUnderACropCuttingItsQuadInHalfKeepsHalf) {
  // Crop 640 -> 500 at the centre: the crop's left edge is x = 70, the middle
  // of the significant quad [60, 80).
  const Size src{640, 360}, out{500, 360};
  WarpMesh m;
  m.allocate(32, 18);
  make_baseline_mesh(Method::kCrop, src, out, &m);
  ASSERT_EQ(m.crop.x, 70.0f);
  const WarpFile wf = export_and_load(test::scratch_dir() + "/crop.warp.jsonl", m, src, out, one_significant_quad());
  ASSERT_EQ(wf.frames.size(), 1u);
  const std::vector<float>* q = wf.frames[0].significance_for_source(1);
  ASSERT_NE(q, nullptr);
  EXPECT_EQ(*q, one_significant_quad());  // floats restored exactly
  SalientAccumulator acc;
  accumulate_salient(*wf.frames[0].eye_for_source(1), src, significance_weights(*q, 32, 18, src), &acc);
  EXPECT_EQ(acc.weight, 400.0);
  EXPECT_EQ(*acc.salient_kept(), 0.5);  // x = 70 .. 79 of 60 .. 79
  EXPECT_NEAR(*acc.shape_distortion(), 0.0, 1e-6);
}

TEST(Eval, ExportedSignificanceUnderAUniformSqueezeHasShapeAQuarter) {
  const Size src{640, 360}, out{480, 360};
  WarpMesh m;
  m.allocate(32, 18);
  make_baseline_mesh(Method::kLinear, src, out, &m);
  const WarpFile wf = export_and_load(test::scratch_dir() + "/linear.warp.jsonl", m, src, out, one_significant_quad());
  const std::vector<float>* q = wf.frames[0].significance_for_source(0);
  ASSERT_NE(q, nullptr);
  SalientAccumulator acc;
  accumulate_salient(*wf.frames[0].eye_for_source(0), src, significance_weights(*q, 32, 18, src), &acc);
  EXPECT_NEAR(*acc.shape_distortion(), 0.25, 1e-6);  // x by 0.75, y by 1
  EXPECT_EQ(*acc.salient_kept(), 1.0);
}

TEST(Eval, TheSignificanceKeyIsOptionalAndChecked) {
  const std::string dir = test::scratch_dir();
  const std::string head =
      "{\"format\":\"stereoretarget-warp\",\"version\":1,\"method\":\"x\",\"source_eye\":[64,36],"
      "\"output_eye\":[48,36],\"grid\":[1,1],\"eyes\":1}\n";
  const std::string eye = "{\"eye\":\"left\",\"source_eye\":0,\"crop\":[0,0,48,36],\"source\":[0,0,64,0,0,36,64,36],"
                          "\"output\":[0,0,48,0,0,36,48,36]";
  test::write_text(dir + "/none.jsonl", head + "{\"frame\":0,\"pts\":0,\"eyes\":[" + eye + "}]}\n");
  WarpFile wf;
  ASSERT_TRUE(load_warp_file(dir + "/none.jsonl", &wf).is_ok());
  EXPECT_EQ(wf.frames[0].significance_for_source(0), nullptr);
  test::write_text(dir + "/one.jsonl", head + "{\"frame\":0,\"pts\":0,\"eyes\":[" + eye + ",\"significance\":[0.7]}]}\n");
  ASSERT_TRUE(load_warp_file(dir + "/one.jsonl", &wf).is_ok());
  ASSERT_NE(wf.frames[0].significance_for_source(0), nullptr);
  EXPECT_EQ(*wf.frames[0].significance_for_source(0), std::vector<float>{0.7f});
  test::write_text(dir + "/two.jsonl",
                   head + "{\"frame\":0,\"pts\":0,\"eyes\":[" + eye + ",\"significance\":[0.7,0.2]}]}\n");
  EXPECT_FALSE(load_warp_file(dir + "/two.jsonl", &wf).is_ok());
}

// The significance reaches the export through the C interface: the floating
// run's values are in [0.1, 1] and higher on the truth foreground than on the
// background; a baseline writes no significance.
TEST(Eval, FloatingExportsASignificanceThatFindsTheForeground) {
  const std::string dir = test::scratch_dir();
  const std::string clip = dir + "/clip.y4m", truth_path = dir + "/truth.json";
  ASSERT_EQ(test::run(test::bin("stereoretarget-sample") + " -o " + clip + " --size 320x180 --frames 16 --truth " +
                      truth_path)
                .exit_code,
            0);
  for (const char* method : {"floating", "linear"}) {
    const test::CommandResult r =
        test::run(test::bin("stereoretarget") + " -i " + clip + " --in-layout sbs --aspect 4:3 --method " + method +
                  " --quiet -o - --export-warp " + dir + "/" + method + ".jsonl > /dev/null");
    ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  }
  WarpFile linear;
  ASSERT_TRUE(load_warp_file(dir + "/linear.jsonl", &linear).is_ok());
  ASSERT_EQ(linear.frames.size(), 16u);
  for (const WarpFrame& f : linear.frames) EXPECT_EQ(f.significance_for_source(0), nullptr);

  sample::TruthFile truth;
  ASSERT_TRUE(sample::load_truth(truth_path, &truth).is_ok());
  WarpFile floating;
  ASSERT_TRUE(load_warp_file(dir + "/floating.jsonl", &floating).is_ok());
  ASSERT_EQ(floating.frames.size(), 16u);
  const Size eye = truth.eye_size;
  double fg = 0, bg = 0;
  int64_t n_fg = 0, n_bg = 0;
  for (const WarpFrame& f : floating.frames)
    for (int e = 0; e < 2; ++e) {
      const std::vector<float>* q = f.significance_for_source(e);
      ASSERT_NE(q, nullptr);
      const WarpMesh& m = *f.eye_for_source(e);
      ASSERT_EQ(q->size(), static_cast<std::size_t>(m.cols) * m.rows);
      for (float v : *q) {
        EXPECT_GE(v, 0.1f);
        EXPECT_LE(v, 1.0f);
      }
      // Per pixel of the truth: its quad's w, on the foreground or not.
      std::vector<uint8_t> mask(static_cast<std::size_t>(eye.width) * eye.height, 0);
      for (const sample::EyeObject& o : truth.per_frame[static_cast<std::size_t>(f.frame)].eyes[e].objects)
        for (const sample::MaskRun& run : o.runs)
          for (int x = run.x; x < run.x + run.length; ++x) mask[static_cast<std::size_t>(run.y) * eye.width + x] = 1;
      for (int y = 0; y < eye.height; ++y)
        for (int x = 0; x < eye.width; ++x) {
          const int c = (2 * x + 1) * m.cols / (2 * eye.width), r = (2 * y + 1) * m.rows / (2 * eye.height);
          const double w = (*q)[static_cast<std::size_t>(r) * m.cols + c];
          if (mask[static_cast<std::size_t>(y) * eye.width + x]) fg += w, ++n_fg;
          else bg += w, ++n_bg;
        }
    }
  ASSERT_GT(n_fg, 0);
  ASSERT_GT(n_bg, 0);
  EXPECT_GT(fg / n_fg, bg / n_bg + 0.1) << "foreground " << fg / n_fg << ", background " << bg / n_bg;
}

// Without truth the measure is taken on the floating run's
// significance (run even when --methods leaves floating out), the texture
// proxy beside it under its own keys.
TEST(Eval, WithoutTruthSalientIsTheSignificanceAndTheTextureStays) {
  const std::string dir = test::scratch_dir();
  const std::string clip = dir + "/clip.y4m";
  ASSERT_EQ(test::run(test::bin("stereoretarget-sample") + " -o " + clip + " --size 320x180 --frames 24 --truth " + dir +
                      "/unused-truth.json")
                .exit_code,
            0);
  const test::CommandResult r = test::run(test::bin("stereoretarget-eval") + " -i " + clip +
                                          " --in-layout sbs --aspect 4:3 --methods linear,crop --json " + dir +
                                          "/out.json --markdown " + dir + "/out.md");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const nlohmann::json j = nlohmann::json::parse(test::read_file(dir + "/out.json"));
  EXPECT_EQ(j["salient_from"], "floating significance");
  EXPECT_FALSE(j["methods"].contains("floating"));
  // Frames 0, 10, 20, both eyes.
  EXPECT_EQ(j["significance_eye_frames"]["used"].get<int>() + j["significance_eye_frames"]["degenerate"].get<int>(), 6);
  EXPECT_GT(j["significance_eye_frames"]["used"].get<int>(), 0);
  const nlohmann::json& lin = j["methods"]["linear"];
  EXPECT_NEAR(lin["shape_distortion"].get<double>(), 0.25, 1e-4);
  EXPECT_NEAR(lin["shape_distortion_texture"].get<double>(), 0.25, 1e-4);
  EXPECT_EQ(lin["salient_kept"].get<double>(), 1.0);
  EXPECT_EQ(lin["salient_kept_texture"].get<double>(), 1.0);
  const nlohmann::json& crop = j["methods"]["crop"];
  EXPECT_LT(crop["salient_kept"].get<double>(), 1.0);
  EXPECT_LT(crop["salient_kept_texture"].get<double>(), 1.0);
  EXPECT_NE(crop["salient_kept"].get<double>(), crop["salient_kept_texture"].get<double>());
  const std::string md = test::read_file(dir + "/out.md");
  EXPECT_NE(md.find("salient from floating significance"), std::string::npos);
  EXPECT_NE(md.find("kept (texture)"), std::string::npos);
  // --summarize carries both.
  ASSERT_EQ(test::run(test::bin("stereoretarget-eval") + " --summarize " + dir + "/sum.md " + dir + "/out.json")
                .exit_code,
            0);
  const std::string sum = test::read_file(dir + "/sum.md");
  // No boxes: the object columns (first) are n/a, the rest as before.
  EXPECT_NE(sum.find("| linear | n/a | n/a | n/a | n/a | n/a | n/a | n/a | 0.9"), std::string::npos) << sum;
  EXPECT_NE(sum.find("| 0.250 | 1.000 | 0.250 | 1.000 |"), std::string::npos) << sum;
}

// The object figures end to end: the sample's boxes through every kind of
// baseline have known answers, and --sheets writes one labelled PNG per
// chosen frame.
TEST(Eval, EndToEndObjectFiguresAndSheets) {
  const std::string dir = test::scratch_dir();
  const std::string clip = dir + "/clip.y4m", truth = dir + "/truth.json", boxes = dir + "/boxes.json";
  ASSERT_EQ(test::run(test::bin("stereoretarget-sample") + " -o " + clip + " --size 320x180 --frames 24 --pan 2" +
                      " --truth " + truth + " --boxes " + boxes)
                .exit_code,
            0);
  const test::CommandResult r =
      test::run(test::bin("stereoretarget-eval") + " -i " + clip + " --in-layout sbs --truth " + truth +
                " --objects " + boxes + " --aspect 4:3 --methods floating,linear,crop,letterbox --json " + dir +
                "/out.json --markdown " + dir + "/out.md --sheets " + dir + "/sheets");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const nlohmann::json j = nlohmann::json::parse(test::read_file(dir + "/out.json"));
  ASSERT_TRUE(j["objects"].is_object());
  EXPECT_EQ(j["objects"]["watched"], true);
  const nlohmann::json& lin = j["methods"]["linear"];
  EXPECT_GT(lin["object_samples"].get<int>(), 24);
  EXPECT_NEAR(lin["object_aspect_mean"].get<double>(), std::log(4.0 / 3.0), 1e-5);
  EXPECT_NEAR(lin["object_aspect_p95"].get<double>(), std::log(4.0 / 3.0), 1e-5);
  EXPECT_NEAR(lin["object_scale_mean"].get<double>(), std::sqrt(0.75), 1e-5);
  EXPECT_NEAR(lin["object_scale_min"].get<double>(), std::sqrt(0.75), 1e-5);
  EXPECT_EQ(lin["object_kept_min"].get<double>(), 1.0);
  const nlohmann::json& crop = j["methods"]["crop"];
  EXPECT_NEAR(crop["object_aspect_p95"].get<double>(), 0.0, 1e-5);
  EXPECT_NEAR(crop["object_scale_min"].get<double>(), 1.0, 1e-5);
  const nlohmann::json& box = j["methods"]["letterbox"];
  EXPECT_NEAR(box["object_aspect_p95"].get<double>(), 0.0, 1e-5);
  EXPECT_NEAR(box["object_scale_mean"].get<double>(), 0.75, 1e-5);
  EXPECT_EQ(box["object_kept_min"].get<double>(), 1.0);
  for (const char* m : {"linear", "crop", "letterbox"}) EXPECT_EQ(j["methods"][m]["jump_px"].get<double>(), 0.0) << m;
  const nlohmann::json& fl = j["methods"]["floating"];
  EXPECT_TRUE(fl["jump_px"].is_number());
  EXPECT_LT(fl["object_aspect_mean"].get<double>(), lin["object_aspect_mean"].get<double>());
  // The headline columns first.
  const std::string md = test::read_file(dir + "/out.md");
  ASSERT_NE(md.find("obj. aspect"), std::string::npos) << md;
  EXPECT_LT(md.find("jump (px)"), md.find("CCef_T"));
  EXPECT_NE(md.find("| linear | 0.288 | 0.288 | 0.866 | 0.866 | 1.000 | 1.000 | 0.00 |"), std::string::npos) << md;
  // Sheets: 1 to 6 frames, at least 24 / 12 = 2 apart.
  std::vector<int> frames;
  for (const auto& e : std::filesystem::directory_iterator(dir + "/sheets")) {
    const std::string name = e.path().filename().string();
    ASSERT_EQ(name.rfind("clip_f", 0), 0u) << name;
    ASSERT_EQ(name.substr(name.size() - 4), ".png") << name;
    frames.push_back(std::stoi(name.substr(6)));
    EXPECT_GT(std::filesystem::file_size(e.path()), 1000u) << name;
  }
  std::sort(frames.begin(), frames.end());
  ASSERT_GE(frames.size(), 4u);
  ASSERT_LE(frames.size(), 6u);
  for (std::size_t i = 1; i < frames.size(); ++i) EXPECT_GE(frames[i] - frames[i - 1], 2);
  // A sheet is the source panel and four method panels (up to 4 a row: two
  // rows), the source at 320 wide.
  const std::string probe = test::ffprobe_json(dir + "/sheets/clip_f" + std::to_string(frames[0]) + ".png");
  const nlohmann::json pj = nlohmann::json::parse(probe);
  EXPECT_EQ(pj["streams"][0]["width"].get<int>(), 8 + 4 * (320 + 8)) << probe;
}

TEST(Eval, BadSheetsOrObjectsFailBeforeTheRuns) {
  const std::string dir = test::scratch_dir();
  test::write_text(dir + "/blocker", "a file, not a folder\n");
  test::write_text(dir + "/boxes.json", "{\"format\": \"stereoretarget-objects\", \"version\": 1}\n");
  const std::string base = test::bin("stereoretarget-eval") + " -i " + dir + "/missing.y4m --aspect 4:3 --json " +
                           dir + "/out.json";
  for (const std::string& extra : {" --sheets " + dir + "/blocker/sheets", " --sheets " + dir + "/blocker",
                                   " --objects " + dir + "/boxes.json", " --objects " + dir + "/absent.json"}) {
    const test::CommandResult r = test::run(base + extra);
    EXPECT_EQ(r.exit_code, 1) << extra << ": " << r.stderr_text;
    EXPECT_EQ(r.stderr_text.rfind("stereoretarget-eval: error: ", 0), 0u) << r.stderr_text;
    EXPECT_EQ(std::count(r.stderr_text.begin(), r.stderr_text.end(), '\n'), 1) << r.stderr_text;
    // Named: the option's folder, or the boxes file (not the missing input).
    EXPECT_EQ(r.stderr_text.find("missing.y4m"), std::string::npos) << r.stderr_text;
  }
  EXPECT_FALSE(test::file_exists(dir + "/out.json"));
}

// --summarize folds the object figures over the clips with watched objects
// only: the mean of the means, the smallest minimum, the largest p95 and jump.
TEST(Eval, SummarizeFoldsTheObjectFiguresOverWatchedClips) {
  const std::string dir = test::scratch_dir();
  auto result = [&](const std::string& name, const std::string& objects, double aspect, double p95, double scale_min,
                    double kept_min, double jump) {
    nlohmann::json m = {{"object_aspect_mean", aspect}, {"object_aspect_p95", p95},
                        {"object_scale_mean", 0.9},     {"object_scale_min", scale_min},
                        {"object_kept_mean", 1.0},      {"object_kept_min", kept_min},
                        {"jump_px", jump},              {"ccef_t", 1.0},
                        {"uncovered_pixels", 0}};
    nlohmann::json j = {{"clip", name}, {"objects", nlohmann::json::parse(objects)}, {"methods", {{"linear", m}}}};
    test::write_text(dir + "/" + name + ".json", j.dump());
    return dir + "/" + name + ".json";
  };
  const std::string a = result("a", "{\"watched\": true}", 0.2, 0.3, 0.8, 0.9, 1.0);
  const std::string b = result("b", "{\"watched\": true}", 0.4, 0.5, 0.6, 0.95, 3.0);
  const std::string c = result("c", "{\"watched\": false}", 9, 9, 0.01, 0.01, 100);  // left out
  const std::string d = result("d", "null", 9, 9, 0.01, 0.01, 100);                   // no boxes: left out
  ASSERT_EQ(test::run(test::bin("stereoretarget-eval") + " --summarize " + dir + "/sum.md " + a + " " + b + " " + c +
                      " " + d)
                .exit_code,
            0);
  const std::string sum = test::read_file(dir + "/sum.md");
  EXPECT_NE(sum.find("| linear | 0.300 | 0.500 | 0.900 | 0.600 | 1.000 | 0.900 | 3.00 | 1.000 |"), std::string::npos)
      << sum;
  EXPECT_NE(sum.find("over the 2 with watched objects"), std::string::npos) << sum;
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
  EXPECT_EQ(j["salient_from"], "truth");
  EXPECT_FALSE(j.contains("significance_eye_frames"));
  for (const char* m : {"floating", "fixed", "linear", "crop", "letterbox", "nonlinear", "widezoom"}) {
    ASSERT_TRUE(j["methods"].contains(m)) << m;
    for (const char* k : {"ccef_t", "ccef_d", "shape_distortion", "salient_kept", "vertical_disparity_max",
                          "vertical_disparity_mean", "jitter", "uncovered_pixels"}) {
      ASSERT_TRUE(j["methods"][m].contains(k)) << m << " " << k;
      EXPECT_TRUE(j["methods"][m][k].is_number()) << m << " " << k;
    }
    // With truth the texture proxy is not measured: its keys are null.
    for (const char* k : {"shape_distortion_texture", "salient_kept_texture"}) {
      ASSERT_TRUE(j["methods"][m].contains(k)) << m << " " << k;
      EXPECT_TRUE(j["methods"][m][k].is_null()) << m << " " << k;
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
