#include <gtest/gtest.h>

#include "tests/test_support.h"

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <random>

#include "platform/mesh.h"
#include "runtime/render.h"

// Counts heap allocations, to check the renderer makes none per call.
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

using test::fill_random;

// A regular grid over `source_display`, warped by output = scale * source +
// offset, showing `crop`.
WarpMesh make_mesh(Size source_display, int cols, int rows, double scale_x, double scale_y, double offset_x,
                   double offset_y, CropWindow crop) {
  WarpMesh mesh;
  mesh.allocate(cols, rows);
  set_regular_source_grid(source_display, &mesh);
  for (std::size_t i = 0; i < mesh.source.size(); ++i)
    mesh.output[i] = Vec2f{static_cast<float>(mesh.source[i].x * scale_x + offset_x),
                           static_cast<float>(mesh.source[i].y * scale_y + offset_y)};
  mesh.crop = crop;
  return mesh;
}

WarpMesh identity_mesh(Size display) {
  int cols, rows;
  default_grid(display, &cols, &rows);
  return make_mesh(display, cols, rows, 1, 1, 0, 0, CropWindow{0, 0, display.width, display.height});
}

int count_value(const Image420& image, int plane, uint8_t value) {
  int n = 0;
  for (int r = 0; r < image.plane_height(plane); ++r)
    for (int c = 0; c < image.plane_width(plane); ++c) n += image.row(plane, r)[c] == value;
  return n;
}

TEST(RenderMeshReference, IdentityCopiesBitExactly) {
  std::mt19937 rng(11);
  for (Size size : {Size{640, 360}, Size{97, 61}, Size{64, 48}, Size{33, 35}, Size{1920, 1080}}) {
    SCOPED_TRACE(::testing::Message() << size.width << "x" << size.height);
    Image420 source, out;
    source.allocate(size.width, size.height);
    fill_random(source, rng);
    out.allocate(size.width, size.height);
    RenderStats stats;
    render_mesh_reference(source, size, identity_mesh(size), out, &stats);
    EXPECT_TRUE(out.same_pixels(source));
    EXPECT_EQ(stats.uncovered_pixels, 0);
  }
}

TEST(RenderMeshReference, IdentityWithIrregularGridCopiesBitExactly) {
  // Vertices at non-integer positions (97 / 7, 61 / 5 ...).
  std::mt19937 rng(12);
  const Size size{97, 61};
  Image420 source, out;
  source.allocate(size.width, size.height);
  fill_random(source, rng);
  out.allocate(size.width, size.height);
  for (auto [cols, rows] : {std::pair{7, 5}, std::pair{1, 1}, std::pair{13, 11}}) {
    out.fill(0, 0, 0);
    render_mesh_reference(source, size, make_mesh(size, cols, rows, 1, 1, 0, 0, {0, 0, size.width, size.height}),
                          out, nullptr);
    EXPECT_TRUE(out.same_pixels(source)) << cols << "x" << rows;
  }
}

TEST(RenderMeshReference, SbsHalfIdentityCopiesBitExactly) {
  // Stored 320x360, displayed 640x360, on both sides.
  std::mt19937 rng(13);
  const Size display{640, 360};
  Image420 source, out;
  source.allocate(320, 360);
  fill_random(source, rng);
  out.allocate(320, 360);
  RenderStats stats;
  render_mesh_reference(source, display, identity_mesh(display), out, &stats);
  EXPECT_TRUE(out.same_pixels(source));
  EXPECT_EQ(stats.uncovered_pixels, 0);
}

TEST(RenderMeshReference, IntegerTranslationShiftsExactly) {
  std::mt19937 rng(14);
  const Size size{160, 90};
  Image420 source, out;
  source.allocate(size.width, size.height);
  fill_random(source, rng);
  out.allocate(size.width, size.height);
  out.fill(7, 7, 7);
  // The warped picture moves by (+3, -2) under a fixed crop: out(u, v) =
  // source(u - 3, v + 2) where covered; 3 columns on the left and 2 rows at
  // the bottom are uncovered and keep their value.
  RenderStats stats;
  render_mesh_reference(source, size, make_mesh(size, 16, 9, 1, 1, 3, -2, {0, 0, size.width, size.height}), out,
                        &stats);
  for (int v = 0; v < size.height; ++v)
    for (int u = 0; u < size.width; ++u) {
      const bool covered = u >= 3 && v < size.height - 2;
      const uint8_t expected = covered ? source.row(0, v + 2)[u - 3] : 7;
      ASSERT_EQ(out.row(0, v)[u], expected) << u << "," << v;
    }
  EXPECT_EQ(stats.uncovered_pixels, int64_t{size.width} * size.height - int64_t{size.width - 3} * (size.height - 2));

  // Moving the crop with the picture gives the source back, all planes.
  out.fill();
  render_mesh_reference(source, size, make_mesh(size, 16, 9, 1, 1, 3, -2, {3, -2, size.width, size.height}), out,
                        &stats);
  EXPECT_TRUE(out.same_pixels(source));
  EXPECT_EQ(stats.uncovered_pixels, 0);

  // A crop inside the moved picture: out(u, v) = source(u + 2, v + 2); the
  // offset is even, so chroma shifts exactly too.
  Image420 window;
  window.allocate(size.width - 10, size.height - 6);
  render_mesh_reference(source, size,
                        make_mesh(size, 16, 9, 1, 1, 3, -2, {5, 0, size.width - 10, size.height - 6}), window,
                        &stats);
  EXPECT_EQ(stats.uncovered_pixels, 0);
  Image420 expected;
  expected.allocate(size.width - 10, size.height - 6);
  copy_rect(source, ImageRect{2, 2, size.width - 10, size.height - 6}, expected);
  EXPECT_TRUE(window.same_pixels(expected));
}

TEST(RenderMeshReference, EvenTranslationShiftsChromaExactly) {
  std::mt19937 rng(15);
  const Size size{96, 64};
  Image420 source, out;
  source.allocate(size.width, size.height);
  fill_random(source, rng);
  out.allocate(size.width, size.height);
  render_mesh_reference(source, size, make_mesh(size, 12, 8, 1, 1, 4, -2, {0, 0, size.width, size.height}), out,
                        nullptr);
  for (int p = 1; p < Image420::kPlanes; ++p)
    for (int k = 0; k < out.plane_height(p) - 1; ++k)
      for (int j = 2; j < out.plane_width(p); ++j) ASSERT_EQ(out.row(p, k)[j], source.row(p, k + 1)[j - 2]);
}

TEST(RenderMeshReference, LinearDownscaleOfARamp) {
  const Size size{640, 360}, target{480, 270};
  Image420 source, out;
  source.allocate(size.width, size.height);
  const auto ramp = [&](double x) { return x * 255.0 / (size.width - 1); };
  source.fill(0, 90, 200);  // chroma constant; luma: the ramp
  for (int r = 0; r < size.height; ++r)
    for (int c = 0; c < size.width; ++c) source.row(0, r)[c] = static_cast<uint8_t>(std::lround(ramp(c)));
  out.allocate(target.width, target.height);
  RenderStats stats;
  render_mesh_reference(source, size, make_mesh(size, 32, 18, 0.75, 0.75, 0, 0, {0, 0, target.width, target.height}),
                        out, &stats);
  EXPECT_EQ(stats.uncovered_pixels, 0);
  for (int v = 0; v < target.height; ++v)
    for (int u = 0; u < target.width; ++u) {
      const double x = (u + 0.5) / 0.75 - 0.5;  // source pixel-index position
      ASSERT_NEAR(out.row(0, v)[u], ramp(x), 1.0) << u << "," << v;
    }
  EXPECT_EQ(count_value(out, 1, 90), out.plane_width(1) * out.plane_height(1));
  EXPECT_EQ(count_value(out, 2, 200), out.plane_width(2) * out.plane_height(2));
}

TEST(RenderMeshReference, LetterboxCountsTheBars) {
  // 640x360 fitted into 480x360: scale 0.75, picture 480x270 at y = 45.
  const Size size{640, 360}, target{480, 360};
  Image420 source, out;
  source.allocate(size.width, size.height);
  source.fill(200, 100, 150);
  out.allocate(target.width, target.height);
  out.fill();
  RenderStats stats;
  render_mesh_reference(source, size, make_mesh(size, 32, 18, 0.75, 0.75, 0, 45, {0, 0, target.width, target.height}),
                        out, &stats);
  EXPECT_EQ(stats.uncovered_pixels, 480 * 90);
  EXPECT_EQ(count_value(out, 0, 16), 480 * 90);
  EXPECT_EQ(count_value(out, 0, 200), 480 * 270);
  for (int v = 0; v < target.height; ++v) EXPECT_EQ(out.row(0, v)[100], v >= 45 && v < 315 ? 200 : 16) << v;
  for (int k = 0; k < out.plane_height(1); ++k)
    EXPECT_EQ(out.row(1, k)[50], k >= 22 && k < 157 ? 100 : 128) << k;  // centres 2k + 1 in [45, 315)
}

TEST(RenderMeshReference, EdgesThroughPixelCentresAreDrawnOnce) {
  // Vertices on half-integers: pixel centres lie exactly on the vertical,
  // horizontal and diagonal edges. The top-left rule takes the left and top
  // boundary columns/rows and leaves the right and bottom ones.
  const Size out_size{50, 40};
  const WarpMesh mesh = make_mesh(Size{40, 32}, 10, 8, 1, 1, 0.5, 0.5, {0, 0, out_size.width, out_size.height});
  const std::vector<int> counts = render_coverage_count(mesh, out_size, 0);
  for (int v = 0; v < out_size.height; ++v)
    for (int u = 0; u < out_size.width; ++u)
      ASSERT_EQ(counts[v * out_size.width + u], u < 40 && v < 32 ? 1 : 0) << u << "," << v;
}

TEST(RenderMeshReference, JitteredMeshDrawsEveryPixelExactlyOnce) {
  std::mt19937 rng(16);
  std::uniform_real_distribution<float> jitter(-0.2f, 0.2f);
  for (Size out_size : {Size{641, 359}, Size{640, 360}, Size{97, 61}}) {
    SCOPED_TRACE(::testing::Message() << out_size.width << "x" << out_size.height);
    for (int trial = 0; trial < 4; ++trial) {
      int cols, rows;
      default_grid(out_size, &cols, &rows);
      WarpMesh mesh = make_mesh(out_size, cols, rows, 1, 1, 0, 0, {0, 0, out_size.width, out_size.height});
      // Interior vertices move by up to 0.2 cell on each axis: every quad
      // stays convex and the boundary stays on the frame edge.
      const float cw = static_cast<float>(out_size.width) / cols, ch = static_cast<float>(out_size.height) / rows;
      for (int r = 1; r < rows; ++r)
        for (int c = 1; c < cols; ++c) {
          Vec2f& o = mesh.output[mesh.vertex_index(c, r)];
          o.x += jitter(rng) * cw;
          o.y += jitter(rng) * ch;
        }
      for (int plane = 0; plane < 2; ++plane) {
        const std::vector<int> counts = render_coverage_count(mesh, out_size, plane);
        ASSERT_EQ(counts.size(), static_cast<std::size_t>(Image420::plane_width(out_size.width, plane)) *
                                     Image420::plane_height(out_size.height, plane));
        for (std::size_t i = 0; i < counts.size(); ++i) ASSERT_EQ(counts[i], 1) << "plane " << plane << " at " << i;
      }
      // The same mesh with the boundary jittered too: every pixel at most once.
      for (int r = 0; r <= rows; ++r)
        for (int c = 0; c <= cols; ++c)
          if (r == 0 || c == 0 || r == rows || c == cols) {
            Vec2f& o = mesh.output[mesh.vertex_index(c, r)];
            o.x += jitter(rng) * cw;
            o.y += jitter(rng) * ch;
          }
      const std::vector<int> counts = render_coverage_count(mesh, out_size, 0);
      int64_t drawn = 0;
      for (int n : counts) {
        ASSERT_LE(n, 1);
        drawn += n;
      }
      // And the renderer's statistic agrees with the rasteriser.
      Image420 source, out;
      source.allocate(out_size.width, out_size.height);
      out.allocate(out_size.width, out_size.height);
      RenderStats stats;
      render_mesh_reference(source, out_size, mesh, out, &stats);
      EXPECT_EQ(stats.uncovered_pixels, int64_t{out_size.width} * out_size.height - drawn);
    }
  }
}

TEST(RenderMeshReference, RandomMeshIsDeterministic) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<float> jitter(-3.0f, 3.0f);
  const Size size{320, 180};
  Image420 source, a, b;
  source.allocate(size.width, size.height);
  fill_random(source, rng);
  WarpMesh mesh = make_mesh(size, 16, 9, 0.9, 1.1, 4.5, -7.25, {2.5f, 1.0f, 300, 190});
  for (Vec2f& o : mesh.output) {
    o.x += jitter(rng);
    o.y += jitter(rng);
  }
  a.allocate(300, 190);
  b.allocate(300, 190);
  render_mesh_reference(source, size, mesh, a, nullptr);
  render_mesh_reference(source, size, mesh, b, nullptr);
  EXPECT_TRUE(a.same_pixels(b));
}

TEST(RenderMeshReference, DoesNotAllocate) {
  std::mt19937 rng(18);
  const Size size{640, 360};
  Image420 source, out;
  source.allocate(size.width, size.height);
  fill_random(source, rng);
  out.allocate(480, 360);
  const WarpMesh mesh = make_mesh(size, 32, 18, 0.75, 1, 0, 0, {0, 0, 480, 360});
  RenderStats stats;
  const long before = g_allocations.load();
  render_mesh_reference(source, size, mesh, out, &stats);
  render_mesh_reference(source, size, mesh, out, nullptr);
  EXPECT_EQ(g_allocations.load(), before);
  EXPECT_EQ(stats.uncovered_pixels, 0);
}

TEST(RenderMeshReference, InvalidMeshDrawsNothing) {
  Image420 source, out;
  source.allocate(64, 64);
  source.fill(200);
  out.allocate(64, 64);
  WarpMesh mesh;  // no cells
  RenderStats stats;
  render_mesh_reference(source, Size{64, 64}, mesh, out, &stats);
  EXPECT_EQ(stats.uncovered_pixels, 64 * 64);
  EXPECT_EQ(count_value(out, 0, 16), 64 * 64);
}

}  // namespace
}  // namespace sr
