// The playback baselines of the evaluation issue: nonlinear and widezoom.
#include <gtest/gtest.h>

#include <cmath>

#include "runtime/methods.h"

namespace sr {
namespace {

WarpMesh baseline(Method m, Size src, Size dst) {
  WarpMesh mesh;
  int cols = 0, rows = 0;
  default_grid(src, &cols, &rows);
  mesh.allocate(cols, rows);
  make_baseline_mesh(m, src, dst, &mesh);
  return mesh;
}

TEST(MethodsEval, NamesRoundTrip) {
  for (Method m : {Method::kNonlinear, Method::kWidezoom}) EXPECT_EQ(parse_method(method_name(m)), m);
  EXPECT_STREQ(method_name(Method::kNonlinear), "nonlinear");
  EXPECT_STREQ(method_name(Method::kWidezoom), "widezoom");
  EXPECT_EQ(parse_method("linear"), Method::kLinear);  // unchanged
}

TEST(MethodsEval, NonlinearEdgesCentreAndMonotone) {
  const Size src{640, 360}, dst{480, 360};
  const WarpMesh m = baseline(Method::kNonlinear, src, dst);
  for (int r = 0; r <= m.rows; ++r) {
    EXPECT_NEAR(m.output[m.vertex_index(0, r)].x, 0, 1e-4);
    EXPECT_NEAR(m.output[m.vertex_index(m.cols, r)].x, 480, 1e-3);
    EXPECT_NEAR(m.output[m.vertex_index(0, r)].y, m.source[m.vertex_index(0, r)].y, 1e-4);  // y untouched
    for (int c = 1; c <= m.cols; ++c)
      EXPECT_GT(m.output[m.vertex_index(c, r)].x, m.output[m.vertex_index(c - 1, r)].x);
  }
  // Centre scale r a = 0.75 * (4/3) = 1; the edge scale 3r - 2 = 0.25.
  const double e = 1e-3;
  EXPECT_NEAR((nonlinear_axis_map(320 + e, 640, 480) - nonlinear_axis_map(320 - e, 640, 480)) / (2 * e), 1.0, 1e-6);
  EXPECT_NEAR((nonlinear_axis_map(640, 640, 480) - nonlinear_axis_map(640 - e, 640, 480)) / e, 0.25, 1e-3);
  // Symmetric about the centre.
  EXPECT_NEAR(nonlinear_axis_map(100, 640, 480) + nonlinear_axis_map(540, 640, 480), 480, 1e-9);
}

TEST(MethodsEval, NonlinearStrongChangeStaysMonotone) {
  // 16:9 -> 1:1: 1/r = 1.78 > 1.4, so a is capped and the centre scale is 0.56 * 1.4.
  for (double x = 0; x < 640; x += 1) EXPECT_LT(nonlinear_axis_map(x, 640, 360), nonlinear_axis_map(x + 1, 640, 360));
}

TEST(MethodsEval, NonlinearWiderTargetBendsY) {
  const Size src{640, 360}, dst{640, 274};
  const WarpMesh m = baseline(Method::kNonlinear, src, dst);
  for (int c = 0; c <= m.cols; ++c) {
    EXPECT_NEAR(m.output[m.vertex_index(c, 0)].y, 0, 1e-4);
    EXPECT_NEAR(m.output[m.vertex_index(c, m.rows)].y, 274, 1e-3);
    EXPECT_NEAR(m.output[m.vertex_index(c, 0)].x, m.source[m.vertex_index(c, 0)].x, 1e-4);
    for (int r = 1; r <= m.rows; ++r) EXPECT_GT(m.output[m.vertex_index(c, r)].y, m.output[m.vertex_index(c, r - 1)].y);
  }
}

TEST(MethodsEval, WidezoomCropTimesStretchIsTheAspectChange) {
  const Size src{640, 360}, dst{480, 360};
  const WarpMesh m = baseline(Method::kWidezoom, src, dst);
  const double r = (480.0 / 360) / (640.0 / 360);  // 0.75
  const double warped_width = m.output[m.vertex_index(m.cols, 0)].x;
  const double stretch = (warped_width / 640) / (360.0 / 360);  // x scale relative to the y scale
  const double crop = 480 / warped_width;                        // share of the warped width kept
  EXPECT_NEAR(stretch, std::sqrt(r), 1e-6);
  EXPECT_NEAR(crop, std::sqrt(r), 1e-6);
  EXPECT_NEAR(stretch * crop, r, 1e-6);
  EXPECT_NEAR(m.crop.x, (warped_width - 480) / 2, 1e-3);  // centred
  EXPECT_EQ(m.crop.y, 0);
  EXPECT_EQ(m.crop.width, 480);
  for (int c = 1; c <= m.cols; ++c) EXPECT_GT(m.output[m.vertex_index(c, 0)].x, m.output[m.vertex_index(c - 1, 0)].x);
}

TEST(MethodsEval, WidezoomWiderTarget) {
  const Size src{640, 360}, dst{640, 274};
  const WarpMesh m = baseline(Method::kWidezoom, src, dst);
  const double r = (274.0 / 640) / (360.0 / 640);
  const double warped_height = m.output[m.vertex_index(0, m.rows)].y;
  EXPECT_NEAR((warped_height / 360) * (274 / warped_height), r, 1e-6);
  EXPECT_NEAR(warped_height / 360, std::sqrt(r), 1e-6);
  EXPECT_NEAR(m.crop.y, (warped_height - 274) / 2, 1e-3);
  EXPECT_NEAR(m.output[m.vertex_index(m.cols, 0)].x, 640, 1e-3);
}

}  // namespace
}  // namespace sr
