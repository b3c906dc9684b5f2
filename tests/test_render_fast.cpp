// The fast renderer against the plain reference (as checkasm compares
// optimised kernels with their C versions), and the renderer's required properties
// of the algorithm itself: exact identity and integer translation, an
// alias-free 2x shrink of a 1-px checkerboard that stays flat as the mesh
// moves, and no allocation per frame.
#include <gtest/gtest.h>

#include "tests/test_support.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>
#include <random>
#include <thread>

#include "platform/mesh.h"
#include "runtime/methods.h"
#include "runtime/render.h"
#include "runtime/render_internal.h"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

// GCC 12 reports the hook's free() of operator new's malloc() as a
// mismatch wherever it inlines both into one function (a false positive,
// see CMakeLists.txt); which functions it inlines them into changes with
// the file's other code, so the warning is off for the whole file.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif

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

// Smooth random content (sums of a few sinusoids) plus a little noise: a
// more natural input than white noise for the reference comparison.
void fill_smooth(Image420& image, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  for (int p = 0; p < Image420::kPlanes; ++p) {
    const double fx = 0.02 + 0.5 * u(rng), fy = 0.02 + 0.5 * u(rng), ph = 6.28 * u(rng);
    for (int r = 0; r < image.plane_height(p); ++r)
      for (int c = 0; c < image.plane_width(p); ++c)
        image.row(p, r)[c] = static_cast<uint8_t>(
            std::clamp(128 + 100 * std::sin(fx * c + ph) * std::cos(fy * r) + 10 * u(rng), 0.0, 255.0));
  }
}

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

struct Diff {
  int max = 0;
  long mismatches = 0;
};
Diff compare(const Image420& a, const Image420& b) {
  Diff d;
  for (int p = 0; p < Image420::kPlanes; ++p)
    for (int r = 0; r < a.plane_height(p); ++r)
      for (int c = 0; c < a.plane_width(p); ++c) {
        const int e = std::abs(a.row(p, r)[c] - b.row(p, r)[c]);
        d.max = std::max(d.max, e);
        d.mismatches += e != 0;
      }
  return d;
}

// Renders with the reference, the fast renderer (its best kernels: the
// AVX-512 ones on a CPU that has them), its AVX2 kernels and its portable
// path into outputs prefilled alike, and checks they agree: at most one
// code value apart (the contract), and in fact identical (what the
// implementation gives today: all evaluate the same integer formula), with
// the same coverage.
void expect_matches_reference(const Image420& source, Size source_display, const WarpMesh& mesh, Size out_size) {
  using render_detail::Kernels;
  Image420 ref, fast, avx2, portable;
  for (Image420* o : {&ref, &fast, &avx2, &portable}) {
    o->allocate(out_size.width, out_size.height);
    o->fill(3, 250, 7);
  }
  RenderStats sr, sf, sa, sp;
  render_mesh_reference(source, source_display, mesh, ref, &sr);
  render_mesh(source, source_display, mesh, fast, &sf);
  render_detail::render_mesh_kernels(source, source_display, mesh, avx2, &sa, Kernels::kAvx2);
  render_mesh_portable(source, source_display, mesh, portable, &sp);
  const Diff d = compare(ref, fast);
  EXPECT_LE(d.max, 1);
  EXPECT_EQ(d.mismatches, 0);
  const Diff da = compare(ref, avx2);
  EXPECT_LE(da.max, 1);
  EXPECT_EQ(da.mismatches, 0);
  EXPECT_TRUE(portable.same_pixels(fast));
  EXPECT_EQ(sr.uncovered_pixels, sf.uncovered_pixels);
  EXPECT_EQ(sr.uncovered_pixels, sa.uncovered_pixels);
  EXPECT_EQ(sr.uncovered_pixels, sp.uncovered_pixels);
}

// A regular mesh from `source` to `out`, interior (and optionally boundary)
// vertices jittered by up to `amount` cells, rotated by `angle` radians
// about the centre.
WarpMesh random_mesh(Size source, Size out, int cols, int rows, double amount, bool boundary, double angle,
                     std::mt19937& rng) {
  WarpMesh mesh = make_mesh(source, cols, rows, static_cast<double>(out.width) / source.width,
                            static_cast<double>(out.height) / source.height, 0, 0, {0, 0, out.width, out.height});
  std::uniform_real_distribution<double> jitter(-amount, amount);
  const double cw = static_cast<double>(out.width) / cols, ch = static_cast<double>(out.height) / rows;
  const double cx = out.width / 2.0, cy = out.height / 2.0, cs = std::cos(angle), sn = std::sin(angle);
  for (int r = 0; r <= rows; ++r)
    for (int c = 0; c <= cols; ++c) {
      Vec2f& o = mesh.output[mesh.vertex_index(c, r)];
      double x = o.x, y = o.y;
      if (boundary || (r > 0 && c > 0 && r < rows && c < cols)) {
        x += jitter(rng) * cw;
        y += jitter(rng) * ch;
      }
      o = Vec2f{static_cast<float>(cx + cs * (x - cx) - sn * (y - cy)),
                static_cast<float>(cy + sn * (x - cx) + cs * (y - cy))};
    }
  return mesh;
}

TEST(RenderMeshFast, MatchesReferenceOnRandomMeshes) {
  std::mt19937 rng(101);
  struct Case {
    Size source, out;
    int cols, rows;
    double jitter;
    bool boundary;
    double angle;
  };
  const Case cases[] = {
      {{640, 360}, {480, 360}, 32, 18, 0.3, false, 0},     // the usual squeeze, warped
      {{640, 360}, {480, 360}, 32, 18, 0.3, true, 0.05},   // ragged boundary, slight rotation
      {{320, 180}, {640, 360}, 16, 9, 0.25, false, 0},     // enlargement: bilinear
      {{640, 360}, {160, 90}, 8, 6, 0.3, false, 0},        // shrink by 4: the scalar path
      {{640, 360}, {250, 170}, 16, 9, 0.3, true, 0.3},     // shrink 2.5x, rotated 17 degrees
      {{97, 61}, {75, 49}, 7, 5, 0.2, true, 0},            // odd sizes everywhere
      {{97, 61}, {33, 35}, 3, 3, 0.2, false, 0.1},
      {{1920, 1080}, {1440, 1080}, 32, 18, 0.3, false, 0}, // the benchmark's size
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(::testing::Message() << c.source.width << "x" << c.source.height << " -> " << c.out.width << "x"
                                      << c.out.height << " jitter " << c.jitter << " angle " << c.angle);
    Image420 source;
    source.allocate(c.source.width, c.source.height);
    for (int trial = 0; trial < 3; ++trial) {
      if (trial == 1) fill_smooth(source, rng);
      else fill_random(source, rng);
      expect_matches_reference(source, c.source, random_mesh(c.source, c.out, c.cols, c.rows, c.jitter, c.boundary,
                                                             c.angle, rng), c.out);
    }
  }
}

// Meshes of cells 1 to 3 px wide: a group of 16 samples sees up to 32
// triangles (the AVX-512 kernels' table lookup for ids more than 16 apart,
// not only the one-load path of ordinary cells), and a mesh row of up to
// 160 triangles fills several batches (flushed within the row).
TEST(RenderMeshFast, MatchesReferenceOnDenseMeshes) {
  std::mt19937 rng(107);
  struct Case {
    Size source, out;
    int cols, rows;
    double jitter, angle;
  };
  const Case cases[] = {
      {{192, 128}, {160, 96}, 80, 6, 0.2, 0},      // 2 px cells, 160 triangles a mesh row
      {{192, 128}, {48, 96}, 48, 12, 0.3, 0.05},   // 1 px cells, squeezed by 4 in x (scalar)
      {{96, 64}, {80, 61}, 40, 30, 0.3, 0.2},      // 2 px cells both ways, odd chroma rows
      {{96, 64}, {75, 49}, 25, 7, 0.25, 0},        // 3 px cells, odd sizes
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(::testing::Message() << c.source.width << "x" << c.source.height << " -> " << c.out.width << "x"
                                      << c.out.height << " grid " << c.cols << "x" << c.rows);
    Image420 source;
    source.allocate(c.source.width, c.source.height);
    for (int trial = 0; trial < 3; ++trial) {
      fill_random(source, rng);
      expect_matches_reference(source, c.source,
                               random_mesh(c.source, c.out, c.cols, c.rows, c.jitter, trial == 2, c.angle, rng), c.out);
    }
  }
}

TEST(RenderMeshFast, MatchesReferenceWithFoldsCropsAndHalfLayouts) {
  std::mt19937 rng(102);
  Image420 source;
  // A folded mesh (vertices thrown far beyond their cells), a crop window
  // off the picture, a half-width stored source and output, and a mesh
  // reaching far outside the source (coordinates clamped).
  source.allocate(320, 360);
  fill_random(source, rng);
  {
    WarpMesh mesh = random_mesh(Size{640, 360}, Size{480, 360}, 16, 9, 1.5, true, 0, rng);
    expect_matches_reference(source, Size{640, 360}, mesh, Size{240, 360});
  }
  {
    WarpMesh mesh = random_mesh(Size{640, 360}, Size{480, 360}, 16, 9, 0.2, false, 0, rng);
    mesh.crop = CropWindow{-37.5f, 20.25f, 400, 300};
    expect_matches_reference(source, Size{640, 360}, mesh, Size{200, 300});
  }
  {
    WarpMesh mesh = make_mesh(Size{640, 360}, 4, 4, 1, 1, 0, 0, {0, 0, 640, 360});
    for (Vec2f& s : mesh.source) s = Vec2f{s.x * 3 - 640, s.y * 3 - 360};  // source far outside
    expect_matches_reference(source, Size{640, 360}, mesh, Size{320, 360});
  }
}

TEST(RenderMeshFast, MatchesReferenceWithBoxesPastTheEdges) {
  // Boxes that hang past the left, right, top and bottom edges by 0 to 15
  // samples, whose taps the reference clamps: the vector kernels read them
  // from the per-row aprons (AVX-512) or fall back to sample_box (AVX2).
  // The source grid is stretched about the centre so the outer cells reach
  // up to `reach` source px beyond the picture, under shrinks of 1 to 3 and
  // a jitter.
  std::mt19937 rng(109);
  const Size source_size{320, 180};
  Image420 source;
  source.allocate(source_size.width, source_size.height);
  for (double reach : {0.5, 2.0, 7.0, 15.0}) {
    for (Size out : {Size{320, 180}, Size{240, 180}, Size{110, 62}}) {
      SCOPED_TRACE(::testing::Message() << "reach " << reach << " out " << out.width << "x" << out.height);
      fill_random(source, rng);
      WarpMesh mesh = random_mesh(source_size, out, 16, 9, 0.2, false, 0, rng);
      const double sx = (source_size.width + 2 * reach) / source_size.width;
      const double sy = (source_size.height + 2 * reach) / source_size.height;
      for (Vec2f& v : mesh.source)
        v = Vec2f{static_cast<float>((v.x - source_size.width / 2.0) * sx + source_size.width / 2.0),
                  static_cast<float>((v.y - source_size.height / 2.0) * sy + source_size.height / 2.0)};
      expect_matches_reference(source, source_size, mesh, out);
    }
  }
}

// The baseline methods' meshes are axis-aligned (by == cx == 0), so the
// AVX-512 kernels draw their spans separably (vertical sums first, the two
// triangles of a cell as one run); meshes whose rows are sheared by less
// than 1/256 sample over a cell (top >> 8 constant along a span, or not,
// depending on the span) mix that path with the general one, and a fold
// mixes it with later triangles drawn over it. All must give the
// reference's bits.
TEST(RenderMeshFast, MatchesReferenceOnAxisAlignedAndNearlyAlignedMeshes) {
  std::mt19937 rng(113);
  const Size sizes[][2] = {{{1920, 1080}, {1440, 1080}}, {{640, 360}, {480, 360}}, {{640, 360}, {360, 360}},
                           {{320, 180}, {480, 270}}, {{97, 61}, {75, 49}}};
  for (const auto& size : sizes) {
    const Size source_size = size[0], out = size[1];
    Image420 source;
    source.allocate(source_size.width, source_size.height);
    fill_random(source, rng);
    for (Method method : {Method::kLinear, Method::kCrop, Method::kLetterbox, Method::kNonlinear, Method::kWidezoom}) {
      SCOPED_TRACE(::testing::Message() << source_size.width << "x" << source_size.height << " -> " << out.width << "x"
                                        << out.height << " method " << static_cast<int>(method));
      int cols, rows;
      default_grid(source_size, &cols, &rows);
      WarpMesh mesh;
      mesh.allocate(cols, rows);
      make_baseline_mesh(method, source_size, out, &mesh);
      expect_matches_reference(source, source_size, mesh, out);
      // Rows sheared by up to 1e-5 .. 1e-3 px per px, and a fold.
      for (double shear : {1e-5, 1e-4, 1e-3}) {
        WarpMesh sheared = mesh;
        std::uniform_real_distribution<double> u(-shear, shear);
        for (Vec2f& v : sheared.output) v.y += static_cast<float>(u(rng) * out.width);
        expect_matches_reference(source, source_size, sheared, out);
      }
      WarpMesh folded = mesh;
      const int v = folded.vertex_index(cols / 2, rows / 2);
      folded.output[v].x += static_cast<float>(1.7 * out.width / cols);
      expect_matches_reference(source, source_size, folded, out);
    }
  }
}

// Axis-aligned meshes (every vertex's x depends only on its column, y only
// on its row, so cx == by == 0: the AVX-512 kernels' axis_row path) with
// irregular columns and rows: cells of different x maps side by side (a
// column two maps can reach, whose owner decides its value), cell edges on
// sample centres (luma and chroma), mirrored meshes (cells drawn right to
// left, so a tied column's owner is drawn first), uneven vertical shrinks
// and a uniform one of 535/256 (a y weight of -1 on some rows, which go to
// the general kernel), sources reaching past the picture (taps clamped),
// odd sizes; the batches whose x scale is beyond the whole-row path's
// limits take the other paths. fast == reference bit for bit.
TEST(RenderMeshFast, MatchesReferenceOnIrregularAxisAlignedMeshes) {
  std::mt19937 rng(131);
  const Size sizes[][2] = {{{1920, 1080}, {1440, 1080}}, {{640, 360}, {480, 200}}, {{333, 301}, {241, 97}},
                           {{97, 61}, {75, 49}}};
  for (const auto& size : sizes) {
    const Size source_size = size[0], out = size[1];
    Image420 source;
    source.allocate(source_size.width, source_size.height);
    fill_random(source, rng);
    for (int trial = 0; trial < 6; ++trial) {
      SCOPED_TRACE(::testing::Message() << source_size.width << "x" << source_size.height << " -> " << out.width << "x"
                                        << out.height << " trial " << trial);
      const int cols = 8 + trial * 5, rows = 3 + trial * 3;
      std::uniform_real_distribution<double> u(0, 1);
      // Output columns: random widths, some edges put on a luma or chroma
      // sample centre; source columns: random widths, reaching past the
      // picture in some trials.
      double ox[40], sx[40], oy[40], sy[40];
      const auto positions = [&](double* v, int n, double from, double to, double spread) {
        double w[40], total = 0;
        for (int i = 0; i < n; ++i) total += w[i] = 1 + spread * u(rng);
        v[0] = from;
        for (int i = 0; i < n; ++i) v[i + 1] = v[i] + (to - from) * w[i] / total;
        v[n] = to;
      };
      positions(ox, cols, 0, out.width, trial < 3 ? 0.5 : 1.0);
      for (int c = 1; c < cols; ++c)
        if (u(rng) < 0.4) ox[c] = std::floor(ox[c]) + (u(rng) < 0.5 ? 0.5 : 1.0);  // on a centre
      const double past = trial % 2 ? 3.5 : 0;
      positions(sx, cols, -past, source_size.width + past, trial < 3 ? 0.5 : 1.0);
      positions(oy, rows, 0, out.height, 1.0);
      positions(sy, rows, 0, source_size.height, 2.0);  // vertical shrinks of about 1 to 3
      if (trial == 5) {
        // A uniform vertical shrink of 535/256, whose box width is one
        // that gives weight 0 = -1 when the box starts 1/256 before a row.
        for (int r = 0; r <= rows; ++r) oy[r] = out.height * static_cast<double>(r) / rows;
        for (int r = 0; r <= rows; ++r) sy[r] = std::min(oy[r] * 535.0 / 256.0, static_cast<double>(source_size.height));
      }
      // Mirrored (trials 2, 4: x; 4 also y): cells drawn right to left,
      // so a tied column's owner is drawn before the other map reaches it.
      const bool mirror_x = trial == 2 || trial == 4, mirror_y = trial == 4;
      WarpMesh mesh;
      mesh.allocate(cols, rows);
      mesh.crop = {0, 0, out.width, out.height};
      for (int r = 0; r <= rows; ++r)
        for (int c = 0; c <= cols; ++c) {
          Vec2f src{static_cast<float>(sx[c]), static_cast<float>(sy[r])};
          Vec2f dst{static_cast<float>(ox[c]), static_cast<float>(oy[r])};
          if (mirror_x) {
            src.x = static_cast<float>(source_size.width - sx[c]);
            dst.x = static_cast<float>(out.width - ox[c]);
          }
          if (mirror_y) {
            src.y = static_cast<float>(source_size.height - sy[r]);
            dst.y = static_cast<float>(out.height - oy[r]);
          }
          mesh.source[mesh.vertex_index(c, r)] = src;
          mesh.output[mesh.vertex_index(c, r)] = dst;
        }
      expect_matches_reference(source, source_size, mesh, out);
    }
  }
}

// Warps shaped like the floating method's solutions: every grid row
// horizontal (one y per row, unevenly spaced: by == 0 everywhere), columns
// leaning by up to a few px per cell (cx != 0) and of uneven widths, the
// boundary floating a little past the picture: the AVX-512 kernels'
// top_row path. fast == reference bit for bit.
TEST(RenderMeshFast, MatchesReferenceOnSolverLikeWarps) {
  std::mt19937 rng(137);
  const Size sizes[][2] = {{{1920, 1080}, {1440, 1080}}, {{640, 360}, {480, 360}}, {{333, 301}, {241, 197}}};
  for (const auto& size : sizes) {
    const Size source_size = size[0], out = size[1];
    Image420 source;
    source.allocate(source_size.width, source_size.height);
    fill_random(source, rng);
    for (double lean : {0.5, 2.5, 6.0}) {
      SCOPED_TRACE(::testing::Message() << source_size.width << "x" << source_size.height << " -> " << out.width << "x"
                                        << out.height << " lean " << lean);
      int cols, rows;
      default_grid(source_size, &cols, &rows);
      WarpMesh mesh;
      mesh.allocate(cols, rows);
      make_baseline_mesh(Method::kLinear, source_size, out, &mesh);
      std::uniform_real_distribution<double> u(-1, 1);
      const double cw = static_cast<double>(out.width) / cols, ch = static_cast<double>(out.height) / rows;
      double row_shift[64], col_shift[64], phase = u(rng) * 3;
      for (int r = 0; r <= rows; ++r) row_shift[r] = (r == 0 || r == rows) ? 0 : 0.3 * ch * u(rng);
      for (int c = 0; c <= cols; ++c) col_shift[c] = (c == 0 || c == cols) ? 0.2 * u(rng) : 0.15 * cw * u(rng);
      for (int r = 0; r <= rows; ++r)
        for (int c = 0; c <= cols; ++c) {
          Vec2f& o = mesh.output[mesh.vertex_index(c, r)];
          // A smooth lean: a few px per cell, varying along the row.
          const double x = o.x + col_shift[c] + lean * r * std::sin(phase + 0.3 * c);
          o = Vec2f{static_cast<float>(x), static_cast<float>(o.y + row_shift[r])};
        }
      expect_matches_reference(source, source_size, mesh, out);
    }
  }
}

TEST(RenderMeshFast, IdentityCopiesBitExactly) {
  std::mt19937 rng(103);
  for (Size size : {Size{640, 360}, Size{97, 61}, Size{33, 35}, Size{1920, 1080}}) {
    SCOPED_TRACE(::testing::Message() << size.width << "x" << size.height);
    Image420 source, out;
    source.allocate(size.width, size.height);
    fill_random(source, rng);
    out.allocate(size.width, size.height);
    int cols, rows;
    default_grid(size, &cols, &rows);
    RenderStats stats;
    render_mesh(source, size, make_mesh(size, cols, rows, 1, 1, 0, 0, {0, 0, size.width, size.height}), out,
                &stats);
    EXPECT_TRUE(out.same_pixels(source));
    EXPECT_EQ(stats.uncovered_pixels, 0);
  }
}

TEST(RenderMeshFast, IntegerTranslationShiftsExactly) {
  std::mt19937 rng(104);
  const Size size{160, 90};
  Image420 source, out;
  source.allocate(size.width, size.height);
  fill_random(source, rng);
  out.allocate(size.width, size.height);
  out.fill(7, 7, 7);
  RenderStats stats;
  render_mesh(source, size, make_mesh(size, 16, 9, 1, 1, 3, -2, {0, 0, size.width, size.height}), out, &stats);
  for (int v = 0; v < size.height; ++v)
    for (int u = 0; u < size.width; ++u) {
      const bool covered = u >= 3 && v < size.height - 2;
      ASSERT_EQ(out.row(0, v)[u], covered ? source.row(0, v + 2)[u - 3] : 7) << u << "," << v;
    }
  EXPECT_EQ(stats.uncovered_pixels, int64_t{size.width} * size.height - int64_t{size.width - 3} * (size.height - 2));
  // An even shift moves chroma exactly too.
  out.fill();
  render_mesh(source, size, make_mesh(size, 16, 9, 1, 1, 4, -2, {0, 0, size.width, size.height}), out, nullptr);
  for (int p = 1; p < Image420::kPlanes; ++p)
    for (int k = 0; k < out.plane_height(p) - 1; ++k)
      for (int j = 2; j < out.plane_width(p); ++j) ASSERT_EQ(out.row(p, k)[j], source.row(p, k + 1)[j - 2]);
}

// A 1-px checkerboard in every plane (levels 16 and 235, as limited-range
// video would carry it).
void fill_checkerboard(Image420& image) {
  for (int p = 0; p < Image420::kPlanes; ++p)
    for (int r = 0; r < image.plane_height(p); ++r)
      for (int c = 0; c < image.plane_width(p); ++c) image.row(p, r)[c] = ((r + c) & 1) ? 235 : 16;
}

// The largest deviation from mid-grey (125.5) over every plane, leaving out
// a `margin` of samples at the border, where the uncovered edge or
// clamping may differ.
double max_deviation(const Image420& image, int margin) {
  double worst = 0;
  for (int p = 0; p < Image420::kPlanes; ++p) {
    const int m = p == 0 ? margin : (margin + 1) / 2;
    for (int r = m; r < image.plane_height(p) - m; ++r)
      for (int c = m; c < image.plane_width(p) - m; ++c) worst = std::max(worst, std::fabs(image.row(p, r)[c] - 125.5));
  }
  return worst;
}

// Tolerance: flat grey within 1 code value of the exact mean 125.5 (the
// 2x2 box average of the pattern is exactly the mean; the integer weights
// keep it to rounding).
constexpr double kFlatTolerance = 1.0;

TEST(RenderPrefilter, CheckerboardShrunkByTwoIsFlatFrameAfterFrame) {
  const Size source_size{320, 180}, target{160, 90};
  Image420 source, fast, ref;
  source.allocate(source_size.width, source_size.height);
  fill_checkerboard(source);
  fast.allocate(target.width, target.height);
  ref.allocate(target.width, target.height);
  // 30 frames: the picture drifts by sub-pixel amounts in both directions
  // under a fixed crop, as a floating warp would move it. Without a
  // prefilter the samples would land on alternating phases of the pattern
  // and flicker between black, white and grey.
  for (int frame = 0; frame < 30; ++frame) {
    SCOPED_TRACE(::testing::Message() << "frame " << frame);
    const double dx = 0.137 * frame, dy = -0.071 * frame;
    const WarpMesh mesh = make_mesh(source_size, 16, 9, 0.5, 0.5, dx, dy, {0, 0, target.width, target.height});
    fast.fill(125, 125, 125);
    ref.fill(125, 125, 125);
    render_mesh(source, source_size, mesh, fast, nullptr);
    render_mesh_reference(source, source_size, mesh, ref, nullptr);
    EXPECT_LE(max_deviation(fast, 6), kFlatTolerance);
    EXPECT_LE(max_deviation(ref, 6), kFlatTolerance);
  }
}

TEST(RenderPrefilter, CheckerboardShrunkByTwoUnderAWarpIsFlat) {
  // A warp whose cells shrink by two on each axis but whose vertices
  // wander by sub-pixel amounts from frame to frame.
  const Size source_size{320, 180}, target{160, 90};
  std::mt19937 rng(105);
  std::uniform_real_distribution<float> wobble(-0.4f, 0.4f);
  Image420 source, out;
  source.allocate(source_size.width, source_size.height);
  fill_checkerboard(source);
  out.allocate(target.width, target.height);
  for (int frame = 0; frame < 10; ++frame) {
    WarpMesh mesh = make_mesh(source_size, 16, 9, 0.5, 0.5, 0, 0, {0, 0, target.width, target.height});
    const float d = wobble(rng), e = wobble(rng);
    for (Vec2f& o : mesh.output) o = Vec2f{o.x + d, o.y + e};
    out.fill(125, 125, 125);
    render_mesh(source, source_size, mesh, out, nullptr);
    EXPECT_LE(max_deviation(out, 6), kFlatTolerance) << "frame " << frame;
  }
}

TEST(RenderPrefilter, ShrinkAveragesAFlatFieldExactly) {
  // Any shrink of a flat colour stays exactly that colour (the weights sum
  // to exactly one): 1.33x, 2.5x and 5x.
  const Size source_size{640, 360};
  Image420 source;
  source.allocate(source_size.width, source_size.height);
  source.fill(93, 61, 200);
  for (Size target : {Size{480, 360}, Size{256, 144}, Size{128, 72}}) {
    Image420 out;
    out.allocate(target.width, target.height);
    RenderStats stats;
    render_mesh(source, source_size, make_mesh(source_size, 32, 18, double(target.width) / source_size.width,
                                               double(target.height) / source_size.height, 0, 0,
                                               {0, 0, target.width, target.height}),
                out, &stats);
    EXPECT_EQ(stats.uncovered_pixels, 0);
    Image420 expected;
    expected.allocate(target.width, target.height);
    expected.fill(93, 61, 200);
    EXPECT_TRUE(out.same_pixels(expected)) << target.width;
  }
}

TEST(RenderPrefilter, ShrinkIsAnAreaAverage) {
  // Shrinking by exactly 3 with cells on sample boundaries: each output
  // sample is the mean of its 3x3 source block, to within one code value
  // (the per-axis weights are 86, 85, 85 / 256).
  std::mt19937 rng(106);
  const Size source_size{96, 48}, target{32, 16};
  Image420 source, out;
  source.allocate(source_size.width, source_size.height);
  fill_random(source, rng);
  out.allocate(target.width, target.height);
  render_mesh(source, source_size, make_mesh(source_size, 8, 4, 1.0 / 3, 1.0 / 3, 0, 0, {0, 0, 32, 16}), out, nullptr);
  for (int v = 0; v < target.height; ++v)
    for (int u = 0; u < target.width; ++u) {
      int sum = 0;
      for (int y = 0; y < 3; ++y)
        for (int x = 0; x < 3; ++x) sum += source.row(0, 3 * v + y)[3 * u + x];
      ASSERT_NEAR(out.row(0, v)[u], sum / 9.0, 1.0) << u << "," << v;
    }
}

TEST(Renderer, OpenChecksSizesAndRenderDoesNotAllocate) {
  std::mt19937 rng(107);
  const Size source_size{1920, 1080}, target{1440, 1080};
  Renderer renderer;
  Image420 source, out, wrong;
  source.allocate(source_size.width, source_size.height);
  fill_random(source, rng);
  out.allocate(target.width, target.height);
  wrong.allocate(640, 360);
  int cols, rows;
  default_grid(source_size, &cols, &rows);
  WarpMesh mesh;
  mesh.allocate(cols, rows);
  make_baseline_mesh(Method::kLinear, source_size, target, &mesh);

  EXPECT_EQ(renderer.render(source, source_size, mesh, out, nullptr).code(), StatusCode::kInternal);
  EXPECT_EQ(renderer.open(Size{0, 1080}, target).code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(renderer.open(source_size, target).is_ok());
  EXPECT_EQ(renderer.render(source, source_size, mesh, wrong, nullptr).code(), StatusCode::kInvalidArgument);

  // Steady state: the hook first proves it counts, then no frame allocates.
  const long probe = g_allocations.load();
  ::operator delete(::operator new(16));  // a call, not a new-expression: never elided
  ASSERT_GT(g_allocations.load(), probe);
  RenderStats stats;
  const long before = g_allocations.load();
  for (int frame = 0; frame < 3; ++frame) ASSERT_TRUE(renderer.render(source, source_size, mesh, out, &stats).is_ok());
  render_mesh_portable(source, source_size, mesh, out, &stats);
  EXPECT_EQ(g_allocations.load(), before);
  EXPECT_EQ(stats.uncovered_pixels, 0);
}

TEST(Renderer, SameBitsOnAnyThread) {
  // Two eyes rendered concurrently, each by its own Renderer, give the bits
  // one thread gives (no shared state; the CPU path is chosen once).
  std::mt19937 rng(108);
  const Size source_size{640, 360}, target{480, 360};
  Image420 eyes[2], alone[2], together[2];
  WarpMesh meshes[2];
  for (int e = 0; e < 2; ++e) {
    eyes[e].allocate(source_size.width, source_size.height);
    fill_random(eyes[e], rng);
    alone[e].allocate(target.width, target.height);
    together[e].allocate(target.width, target.height);
    meshes[e] = random_mesh(source_size, target, 32, 18, 0.15, false, 0, rng);
  }
  Renderer renderers[2];
  for (Renderer& r : renderers) ASSERT_TRUE(r.open(source_size, target).is_ok());
  for (int e = 0; e < 2; ++e) ASSERT_TRUE(renderers[e].render(eyes[e], source_size, meshes[e], alone[e], nullptr).is_ok());
  std::thread threads[2];
  for (int e = 0; e < 2; ++e)
    threads[e] = std::thread([&, e] { (void)renderers[e].render(eyes[e], source_size, meshes[e], together[e], nullptr); });
  for (std::thread& t : threads) t.join();
  for (int e = 0; e < 2; ++e) EXPECT_TRUE(alone[e].same_pixels(together[e])) << "eye " << e;
}

}  // namespace
}  // namespace sr

namespace sr {
namespace {

// Degenerate meshes (docs/FAULTS.md): every quad collapsed to a point, NaN
// and Inf vertices, coordinates far outside any frame. Reference and fast
// renderers must agree bit for bit, draw nothing from the bad quads, and
// count what stays uncovered.
TEST(Renderer, DegenerateMeshesAreDrawnSafelyAndAlike) {
  std::mt19937 rng(311);
  const Size source_size{320, 180}, target{240, 180};
  Image420 source, fast, reference;
  source.allocate(source_size.width, source_size.height);
  fill_random(source, rng);
  fast.allocate(target.width, target.height);
  reference.allocate(target.width, target.height);
  int cols, rows;
  default_grid(source_size, &cols, &rows);
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  Renderer renderer;
  ASSERT_TRUE(renderer.open(source_size, target).is_ok());
  for (int kind = 0; kind < 4; ++kind) {
    SCOPED_TRACE(kind);
    WarpMesh mesh;
    mesh.allocate(cols, rows);
    make_baseline_mesh(Method::kLinear, source_size, target, &mesh);
    for (std::size_t i = 0; i < mesh.output.size(); ++i) {
      if (kind == 0) mesh.output[i] = Vec2f{120.5f, 90.5f};              // all collapsed
      if (kind == 1 && i % 7 == 3) mesh.output[i].x = nan;               // scattered NaN
      if (kind == 2 && i % 11 == 5) mesh.output[i].y = inf;              // scattered Inf
      if (kind == 3 && i % 5 == 0) mesh.output[i] = Vec2f{3e9f, -3e9f};  // absurdly far
    }
    fast.fill(16, 128, 128);
    reference.fill(16, 128, 128);
    RenderStats fast_stats, reference_stats;
    ASSERT_TRUE(renderer.render(source, source_size, mesh, fast, &fast_stats).is_ok());
    render_mesh_reference(source, source_size, mesh, reference, &reference_stats);
    EXPECT_TRUE(fast.same_pixels(reference));
    EXPECT_EQ(fast_stats.uncovered_pixels, reference_stats.uncovered_pixels);
    if (kind == 0) {
      EXPECT_EQ(fast_stats.uncovered_pixels, target.width * target.height);
    } else {
      EXPECT_GT(fast_stats.uncovered_pixels, 0);
      EXPECT_LT(fast_stats.uncovered_pixels, target.width * target.height);
    }
  }
}

}  // namespace
}  // namespace sr
