#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "platform/image.h"
#include "runtime/methods.h"
#include "runtime/render.h"

namespace sr {
namespace {

Size target_of(Size source, int aw, int ah) {
  Size out{-1, -1};
  const Status s = target_size_from_aspect(source, aw, ah, &out);
  EXPECT_TRUE(s.is_ok()) << s.message();
  return out;
}

StatusCode target_code(Size source, int aw, int ah) {
  Size out;
  return target_size_from_aspect(source, aw, ah, &out).code();
}

TEST(Methods, ParseAndName) {
  for (Method m : {Method::kLinear, Method::kCrop, Method::kLetterbox}) {
    const auto parsed = parse_method(method_name(m));
    ASSERT_TRUE(parsed.has_value());
    EXPECT_EQ(*parsed, m);
  }
  EXPECT_STREQ(method_name(Method::kLinear), "linear");
  EXPECT_STREQ(method_name(Method::kCrop), "crop");
  EXPECT_STREQ(method_name(Method::kLetterbox), "letterbox");
  EXPECT_FALSE(parse_method("Linear").has_value());
  EXPECT_FALSE(parse_method("").has_value());
  EXPECT_FALSE(parse_method("stretch").has_value());
}

TEST(Methods, TargetSizeFromAspect) {
  EXPECT_EQ(target_of({640, 360}, 4, 3), (Size{480, 360}));
  EXPECT_EQ(target_of({640, 360}, 21, 9), (Size{640, 274}));
  EXPECT_EQ(target_of({1920, 1080}, 4, 3), (Size{1440, 1080}));
  EXPECT_EQ(target_of({1920, 1080}, 21, 9), (Size{1920, 822}));  // 822.86 -> 822 (nearest even)
  EXPECT_EQ(target_of({1280, 720}, 1, 1), (Size{720, 720}));
  // Equal aspect: unchanged, however written.
  EXPECT_EQ(target_of({640, 360}, 16, 9), (Size{640, 360}));
  EXPECT_EQ(target_of({640, 360}, 32, 18), (Size{640, 360}));
  // Tall source: 9:16.
  EXPECT_EQ(target_of({360, 640}, 9, 16), (Size{360, 640}));
  EXPECT_EQ(target_of({360, 640}, 1, 1), (Size{360, 360}));   // wider: keep the width
  EXPECT_EQ(target_of({360, 640}, 9, 20), (Size{288, 640}));  // narrower: keep the height
  // Rounding to the nearest even integer: 360 * 5 / 7 = 257.1 -> 258.
  EXPECT_EQ(target_of({640, 360}, 5, 7), (Size{258, 360}));
  // Odd sizes come out even.
  EXPECT_EQ(target_of({641, 361}, 4, 3), (Size{482, 362}));
}

TEST(Methods, TargetSizeRejectsTooSmallAndBadAspects) {
  EXPECT_EQ(target_code({31, 100}, 4, 3), StatusCode::kInvalidArgument);
  EXPECT_EQ(target_code({100, 31}, 4, 3), StatusCode::kInvalidArgument);
  EXPECT_EQ(target_code({40, 32}, 4, 3), StatusCode::kInvalidArgument);  // 40x30
  EXPECT_EQ(target_code({640, 360}, 1, 20), StatusCode::kInvalidArgument);  // 18x360
  EXPECT_EQ(target_code({640, 360}, 0, 3), StatusCode::kInvalidArgument);
  EXPECT_EQ(target_code({640, 360}, 4, -3), StatusCode::kInvalidArgument);
  EXPECT_EQ(target_of({640, 360}, 1, 10), (Size{36, 360}));
  EXPECT_EQ(target_of({32, 32}, 1, 1), (Size{32, 32}));
}

WarpMesh baseline(Method m, Size source, Size target) {
  int cols, rows;
  default_grid(source, &cols, &rows);
  WarpMesh mesh;
  mesh.allocate(cols, rows);
  make_baseline_mesh(m, source, target, &mesh);
  return mesh;
}

// Output position of source corner (c, r) of the grid.
Vec2f corner(const WarpMesh& mesh, int c, int r) { return mesh.output[mesh.vertex_index(c * mesh.cols, r * mesh.rows)]; }

struct Case {
  Size source, target;
};
const Case kCases[] = {{{640, 360}, {480, 360}}, {{640, 360}, {640, 274}}, {{1920, 1080}, {1440, 1080}},
                       {{360, 640}, {288, 640}}, {{640, 360}, {640, 360}}};

TEST(Methods, LinearMapsCornersToCorners) {
  for (const Case& k : kCases) {
    const WarpMesh mesh = baseline(Method::kLinear, k.source, k.target);
    EXPECT_EQ(mesh.source[mesh.vertex_index(mesh.cols, mesh.rows)], (Vec2f{float(k.source.width), float(k.source.height)}));
    EXPECT_EQ(corner(mesh, 0, 0), (Vec2f{0, 0}));
    EXPECT_EQ(corner(mesh, 1, 0), (Vec2f{float(k.target.width), 0}));
    EXPECT_EQ(corner(mesh, 0, 1), (Vec2f{0, float(k.target.height)}));
    EXPECT_EQ(corner(mesh, 1, 1), (Vec2f{float(k.target.width), float(k.target.height)}));
    EXPECT_EQ(mesh.crop.x, 0);
    EXPECT_EQ(mesh.crop.y, 0);
    EXPECT_EQ(mesh.crop.width, k.target.width);
    EXPECT_EQ(mesh.crop.height, k.target.height);
  }
}

// Uniform scale of the mesh, checked on every cell edge.
double uniform_scale(const WarpMesh& mesh) {
  const Vec2f s = mesh.source[mesh.vertex_index(1, 1)], o = mesh.output[mesh.vertex_index(1, 1)];
  const Vec2f s0 = mesh.source[0], o0 = mesh.output[0];
  const double scale = (o.x - o0.x) / (s.x - s0.x);
  EXPECT_NEAR((o.y - o0.y) / (s.y - s0.y), scale, 1e-5);
  for (std::size_t i = 0; i < mesh.source.size(); ++i) {
    EXPECT_NEAR(mesh.output[i].x - o0.x, scale * (mesh.source[i].x - s0.x), 1e-3);
    EXPECT_NEAR(mesh.output[i].y - o0.y, scale * (mesh.source[i].y - s0.y), 1e-3);
  }
  return scale;
}

TEST(Methods, CropKeepsCentreAndProportionsAndFills) {
  for (const Case& k : kCases) {
    SCOPED_TRACE(::testing::Message() << k.target.width << "x" << k.target.height);
    const WarpMesh mesh = baseline(Method::kCrop, k.source, k.target);
    const double s = uniform_scale(mesh);
    EXPECT_NEAR(s, std::max(double(k.target.width) / k.source.width, double(k.target.height) / k.source.height), 1e-6);
    EXPECT_EQ(mesh.crop.width, k.target.width);
    EXPECT_EQ(mesh.crop.height, k.target.height);
    // The source centre lands on the centre of the shown window.
    const Vec2f a = corner(mesh, 0, 0), b = corner(mesh, 1, 1);
    EXPECT_NEAR((a.x + b.x) / 2 - mesh.crop.x, k.target.width / 2.0, 1e-3);
    EXPECT_NEAR((a.y + b.y) / 2 - mesh.crop.y, k.target.height / 2.0, 1e-3);
    // The window lies inside the warped picture.
    EXPECT_GE(mesh.crop.x, a.x - 1e-3);
    EXPECT_GE(mesh.crop.y, a.y - 1e-3);
    EXPECT_LE(mesh.crop.x + mesh.crop.width, b.x + 1e-3);
    EXPECT_LE(mesh.crop.y + mesh.crop.height, b.y + 1e-3);
  }
  // 640x360 -> 480x360: scale 1, window x in [80, 560).
  const WarpMesh mesh = baseline(Method::kCrop, {640, 360}, {480, 360});
  EXPECT_EQ(mesh.crop.x, 80);
  EXPECT_EQ(mesh.crop.y, 0);
  EXPECT_EQ(corner(mesh, 1, 1), (Vec2f{640, 360}));
}

TEST(Methods, LetterboxBarsHaveTheRightSize) {
  for (const Case& k : kCases) {
    SCOPED_TRACE(::testing::Message() << k.target.width << "x" << k.target.height);
    const WarpMesh mesh = baseline(Method::kLetterbox, k.source, k.target);
    const double s = uniform_scale(mesh);
    EXPECT_NEAR(s, std::min(double(k.target.width) / k.source.width, double(k.target.height) / k.source.height), 1e-6);
    EXPECT_EQ(mesh.crop.x, 0);
    EXPECT_EQ(mesh.crop.y, 0);
    EXPECT_EQ(mesh.crop.width, k.target.width);
    EXPECT_EQ(mesh.crop.height, k.target.height);
    const Vec2f a = corner(mesh, 0, 0), b = corner(mesh, 1, 1);
    // Equal bars on both sides; the picture touches the other two edges.
    EXPECT_NEAR(a.x, k.target.width - b.x, 1e-3);
    EXPECT_NEAR(a.y, k.target.height - b.y, 1e-3);
    EXPECT_TRUE(std::fabs(a.x) < 1e-3 || std::fabs(a.y) < 1e-3);
    EXPECT_NEAR(b.x - a.x, s * k.source.width, 1e-3);
    EXPECT_NEAR(b.y - a.y, s * k.source.height, 1e-3);
  }
  // 640x360 -> 480x360: picture 480x270, bars of 45 rows.
  const WarpMesh mesh = baseline(Method::kLetterbox, {640, 360}, {480, 360});
  EXPECT_EQ(corner(mesh, 0, 0), (Vec2f{0, 45}));
  EXPECT_EQ(corner(mesh, 1, 1), (Vec2f{480, 315}));
  // 640x360 -> 640x274: picture 487.1 x 274, bars of 76.4 columns.
  const WarpMesh wide = baseline(Method::kLetterbox, {640, 360}, {640, 274});
  EXPECT_NEAR(corner(wide, 0, 0).x, (640 - 640 * 274.0 / 360) / 2, 1e-3);
  EXPECT_EQ(corner(wide, 0, 0).y, 0);
}

// Renders `source_image` (or a flat grey picture) with the baseline mesh into
// `out_image` (or a scratch image) and returns the uncovered luma pixels.
int64_t render_uncovered(Method m, Size source_size, Size target, Image420* out_image = nullptr,
                         const Image420* source_image = nullptr) {
  Image420 source, scratch;
  if (!source_image) {
    source.allocate(source_size.width, source_size.height);
    source.fill(120, 100, 140);
    source_image = &source;
  }
  // Image420 is not copyable (its plane pointers would dangle): render in place.
  Image420& out = out_image ? *out_image : scratch;
  out.allocate(target.width, target.height);
  RenderStats stats;
  render_mesh_reference(*source_image, source_size, baseline(m, source_size, target), out, &stats);
  return stats.uncovered_pixels;
}

TEST(Methods, RenderedCoverage) {
  const Size source{640, 360};
  Image420 out;
  EXPECT_EQ(render_uncovered(Method::kLinear, source, {480, 360}, &out), 0);
  EXPECT_EQ(out.width(), 480);
  EXPECT_EQ(out.height(), 360);
  EXPECT_EQ(render_uncovered(Method::kCrop, source, {480, 360}), 0);
  EXPECT_EQ(render_uncovered(Method::kLetterbox, source, {480, 360}), 480 * (360 - 270));
  EXPECT_EQ(render_uncovered(Method::kLinear, source, {640, 274}), 0);
  EXPECT_EQ(render_uncovered(Method::kCrop, source, {640, 274}), 0);
  // Picture x in [76.44, 563.56): centres of columns 76..563 inside, 488 of 640.
  EXPECT_EQ(render_uncovered(Method::kLetterbox, source, {640, 274}), (640 - 488) * 274);
  EXPECT_EQ(render_uncovered(Method::kLinear, {1920, 1080}, {1440, 1080}), 0);
  EXPECT_EQ(render_uncovered(Method::kCrop, {1920, 1080}, {1440, 1080}), 0);
}

TEST(Methods, CropAtScaleOneIsTheCentreWindow) {
  std::mt19937 rng(21);
  Image420 source, out, expected;
  source.allocate(640, 360);
  for (int p = 0; p < Image420::kPlanes; ++p)
    for (int r = 0; r < source.plane_height(p); ++r)
      for (int c = 0; c < source.plane_width(p); ++c) source.row(p, r)[c] = static_cast<uint8_t>(rng());
  EXPECT_EQ(render_uncovered(Method::kCrop, {640, 360}, {480, 360}, &out, &source), 0);
  expected.allocate(480, 360);
  copy_rect(source, ImageRect{80, 0, 480, 360}, expected);
  EXPECT_TRUE(out.same_pixels(expected));
}

}  // namespace
}  // namespace sr
