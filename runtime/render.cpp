#include "runtime/render.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>

// The reference renderer. Conventions (render.h, mesh.h):
//
// * Spaces. Rasterisation runs in the output eye's stored luma pixels: a
//   warped point w maps to ((w.x - crop.x) * out_stored_w / crop.width,
//   (w.y - crop.y) * out_stored_h / crop.height), so stored pixel (u, v) is
//   centred at (u + 0.5, v + 0.5), i.e. at the warped display point
//   crop + ((u + 0.5) * display_w / stored_w, (v + 0.5) * display_h /
//   stored_h). Source vertices are taken to the source's stored luma pixels:
//   s * (source.width() / source_display.width, ...). Luma is then sampled at
//   (sx - 0.5, sy - 0.5) in pixel-index space, chroma at (sx / 2 - 0.5,
//   sy / 2 - 0.5); chroma sample (j, k) is centred at stored luma position
//   (2j + 1, 2k + 1).
//
// * Coverage is exact: vertices are snapped to 1/256 of a stored pixel and
//   the edge functions are evaluated in 64-bit integers, so the two
//   triangles sharing an edge see exactly opposite values there and the
//   top-left rule gives every sample on the edge to exactly one of them.
//   Samples are tested at their centre, with one exception: the last chroma
//   column (row) of an odd-width (odd-height) image is centred on the
//   image's right (bottom) edge, which the fill rule leaves uncovered even
//   for a mesh that covers the whole frame; it is tested at the centre of
//   the part of its footprint inside the image (the centre of the last luma
//   pixel) instead. Its colour is still interpolated at its true centre.
//
// * Interpolation runs in double from the unsnapped vertices (so snapping
//   never perturbs the colours: an identity mesh copies bit exactly), as the
//   per-triangle affine map output -> source.
//
// * Folded (negatively oriented) triangles are drawn too, like a GPU with
//   culling off; they count negatively in the coverage statistic, so a mesh
//   with a fold-over but an intact boundary still reports its true uncovered
//   area. Degenerate triangles (zero snapped area) are skipped, and so are
//   triangles with a non-finite vertex or one beyond 2^20 px (it would
//   overflow the fixed-point arithmetic).
//
// * No allocation: everything lives on the stack.

namespace sr {
namespace {

constexpr int kSubpixelBits = 8;
constexpr int64_t kSubpixelOne = int64_t{1} << kSubpixelBits;
constexpr double kSubpixelScale = static_cast<double>(kSubpixelOne);
constexpr double kMaxCoordinate = 1 << 20;  // stored pixels, either space

struct Vec2d {
  double x = 0, y = 0;
};

// The scales between the mesh's display coordinates and stored pixels.
struct Spaces {
  double crop_x = 0, crop_y = 0;
  double out_x_scale = 1, out_y_scale = 1;  // warped display -> output stored
  double src_x_scale = 1, src_y_scale = 1;  // source display -> source stored
};

// One triangle ready for rasterisation, positively oriented.
struct Triangle {
  int64_t x[3], y[3];        // snapped output stored position, 1/256 px
  int64_t min_x, max_x, min_y, max_y;
  Vec2d origin;              // output stored position of vertex 0
  Vec2d source_origin;       // source stored position of vertex 0
  double m00, m01, m10, m11; // d source / d output
  int sign;                  // +1, or -1 when the mesh had it folded

  // Source stored luma position of the output stored luma point p.
  Vec2d source_at(double px, double py) const {
    const double dx = px - origin.x, dy = py - origin.y;
    return {source_origin.x + m00 * dx + m01 * dy, source_origin.y + m10 * dx + m11 * dy};
  }
};

bool usable(double v) { return std::isfinite(v) && std::fabs(v) <= kMaxCoordinate; }

bool setup_triangle(const WarpMesh& mesh, const Spaces& sp, int i0, int i1, int i2, Triangle* t) {
  const int idx[3] = {i0, i1, i2};
  Vec2d o[3], s[3];
  for (int k = 0; k < 3; ++k) {
    const Vec2f& w = mesh.output[idx[k]];
    const Vec2f& src = mesh.source[idx[k]];
    o[k] = {(static_cast<double>(w.x) - sp.crop_x) * sp.out_x_scale,
            (static_cast<double>(w.y) - sp.crop_y) * sp.out_y_scale};
    s[k] = {static_cast<double>(src.x) * sp.src_x_scale, static_cast<double>(src.y) * sp.src_y_scale};
    if (!usable(o[k].x) || !usable(o[k].y) || !usable(s[k].x) || !usable(s[k].y)) return false;
    t->x[k] = std::llround(o[k].x * kSubpixelScale);
    t->y[k] = std::llround(o[k].y * kSubpixelScale);
  }
  const int64_t area = (t->x[1] - t->x[0]) * (t->y[2] - t->y[0]) - (t->y[1] - t->y[0]) * (t->x[2] - t->x[0]);
  if (area == 0) return false;
  t->sign = 1;
  if (area < 0) {
    std::swap(t->x[1], t->x[2]);
    std::swap(t->y[1], t->y[2]);
    std::swap(o[1], o[2]);
    std::swap(s[1], s[2]);
    t->sign = -1;
  }
  t->min_x = std::min({t->x[0], t->x[1], t->x[2]});
  t->max_x = std::max({t->x[0], t->x[1], t->x[2]});
  t->min_y = std::min({t->y[0], t->y[1], t->y[2]});
  t->max_y = std::max({t->y[0], t->y[1], t->y[2]});

  // Affine map output -> source: source = s0 + M (p - o0), with
  // M = [s1 - s0, s2 - s0] [o1 - o0, o2 - o0]^-1. For an identity mesh the
  // products below coincide term by term, so M is exactly the identity.
  Vec2d e1{o[1].x - o[0].x, o[1].y - o[0].y}, e2{o[2].x - o[0].x, o[2].y - o[0].y};
  double det = e1.x * e2.y - e1.y * e2.x;
  if (det == 0) {
    // Degenerate in double but not once snapped (a sliver): use the snapped
    // geometry, which is not degenerate.
    for (int k = 0; k < 3; ++k) o[k] = {t->x[k] / kSubpixelScale, t->y[k] / kSubpixelScale};
    e1 = {o[1].x - o[0].x, o[1].y - o[0].y};
    e2 = {o[2].x - o[0].x, o[2].y - o[0].y};
    det = e1.x * e2.y - e1.y * e2.x;
  }
  const Vec2d f1{s[1].x - s[0].x, s[1].y - s[0].y}, f2{s[2].x - s[0].x, s[2].y - s[0].y};
  t->m00 = (f1.x * e2.y - f2.x * e1.y) / det;
  t->m01 = (f2.x * e1.x - f1.x * e2.x) / det;
  t->m10 = (f1.y * e2.y - f2.y * e1.y) / det;
  t->m11 = (f2.y * e1.x - f1.y * e2.x) / det;
  t->origin = o[0];
  t->source_origin = s[0];
  return true;
}

// The samples of one plane, in the output's stored luma coordinates.
struct PlaneGrid {
  int width = 0, height = 0;            // samples of the plane
  int luma_width = 0, luma_height = 0;  // the output's stored luma size
  int shift = 0;                        // 0 luma, 1 chroma

  // Fixed-point test coordinate of sample i along an axis of `luma_n` luma
  // pixels: the centre of the sample's footprint clipped to the image.
  int64_t test_coordinate(int i, int luma_n) const {
    const int64_t lo = int64_t{i} << shift;
    const int64_t hi = std::min<int64_t>(lo + (int64_t{1} << shift), luma_n);
    return (lo + hi) * (kSubpixelOne / 2);
  }
  // True centre of sample i, in stored luma pixels: i + 0.5 or 2i + 1.
  double centre(int i) const { return (i + 0.5) * static_cast<double>(1 << shift); }
};

int64_t floor_div(int64_t a, int64_t b) {  // b > 0
  const int64_t q = a / b;
  return (a % b != 0 && a < 0) ? q - 1 : q;
}

// Calls visit(i, k) for every sample (i, k) of the plane the triangle covers.
template <class Visit>
void rasterise(const Triangle& t, const PlaneGrid& g, Visit&& visit) {
  const int64_t footprint = kSubpixelOne << g.shift;
  const int i0 = static_cast<int>(std::max<int64_t>(0, floor_div(t.min_x, footprint)));
  const int i1 = static_cast<int>(std::min<int64_t>(g.width - 1, floor_div(t.max_x, footprint)));
  const int k0 = static_cast<int>(std::max<int64_t>(0, floor_div(t.min_y, footprint)));
  const int k1 = static_cast<int>(std::min<int64_t>(g.height - 1, floor_div(t.max_y, footprint)));
  if (i0 > i1 || k0 > k1) return;

  // Edge a -> b: E(p) = dx (py - ay) - dy (px - ax), positive inside. A
  // sample exactly on the edge belongs to the triangle when the edge is a
  // top edge (horizontal, interior below: dy == 0, dx > 0) or a left edge
  // (interior to its right: dy < 0); the triangle across the edge traverses
  // it the other way round and so gets the opposite answer.
  int64_t dx[3], dy[3], bias[3];
  for (int e = 0; e < 3; ++e) {
    const int a = e, b = (e + 1) % 3;
    dx[e] = t.x[b] - t.x[a];
    dy[e] = t.y[b] - t.y[a];
    const bool top_left = dy[e] < 0 || (dy[e] == 0 && dx[e] > 0);
    bias[e] = top_left ? 0 : -1;  // inside iff E + bias >= 0
  }
  for (int k = k0; k <= k1; ++k) {
    const int64_t py = g.test_coordinate(k, g.luma_height);
    int64_t row[3];
    for (int e = 0; e < 3; ++e) row[e] = dx[e] * (py - t.y[e]) + dy[e] * t.x[e] + bias[e];
    for (int i = i0; i <= i1; ++i) {
      const int64_t px = g.test_coordinate(i, g.luma_width);
      if (row[0] - dy[0] * px >= 0 && row[1] - dy[1] * px >= 0 && row[2] - dy[2] * px >= 0) visit(i, k);
    }
  }
}

// Bilinear sample of a plane at pixel-index coordinates (x, y), clamped to
// the edge, rounded to nearest.
uint8_t sample_bilinear(const uint8_t* base, int stride, int w, int h, double x, double y) {
  x = std::clamp(x, 0.0, static_cast<double>(w - 1));
  y = std::clamp(y, 0.0, static_cast<double>(h - 1));
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);  // floor: x, y >= 0
  const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const double fx = x - x0, fy = y - y0;
  const uint8_t* r0 = base + static_cast<std::ptrdiff_t>(y0) * stride;
  const uint8_t* r1 = base + static_cast<std::ptrdiff_t>(y1) * stride;
  const double top = r0[x0] * (1.0 - fx) + r0[x1] * fx;
  const double bottom = r1[x0] * (1.0 - fx) + r1[x1] * fx;
  const double v = std::floor(top * (1.0 - fy) + bottom * fy + 0.5);
  return static_cast<uint8_t>(std::clamp(v, 0.0, 255.0));
}

bool mesh_is_valid(const WarpMesh& mesh) {
  if (mesh.cols <= 0 || mesh.rows <= 0 || mesh.crop.width <= 0 || mesh.crop.height <= 0) return false;
  const std::size_t n = static_cast<std::size_t>(mesh.cols + 1) * (mesh.rows + 1);
  return mesh.source.size() == n && mesh.output.size() == n;
}

Spaces make_spaces(const WarpMesh& mesh, Size out_stored, Size source_stored, Size source_display) {
  Spaces sp;
  sp.crop_x = mesh.crop.x;
  sp.crop_y = mesh.crop.y;
  sp.out_x_scale = static_cast<double>(out_stored.width) / mesh.crop.width;
  sp.out_y_scale = static_cast<double>(out_stored.height) / mesh.crop.height;
  sp.src_x_scale = static_cast<double>(source_stored.width) / source_display.width;
  sp.src_y_scale = static_cast<double>(source_stored.height) / source_display.height;
  return sp;
}

PlaneGrid plane_grid(Size out_stored, int plane) {
  PlaneGrid g;
  g.width = Image420::plane_width(out_stored.width, plane);
  g.height = Image420::plane_height(out_stored.height, plane);
  g.luma_width = out_stored.width;
  g.luma_height = out_stored.height;
  g.shift = plane == 0 ? 0 : 1;
  return g;
}

// Calls per_triangle(t) for both triangles of every quad, row by row.
template <class PerTriangle>
void for_each_triangle(const WarpMesh& mesh, const Spaces& sp, PerTriangle&& per_triangle) {
  Triangle t;
  for (int r = 0; r < mesh.rows; ++r)
    for (int c = 0; c < mesh.cols; ++c) {
      const int v00 = mesh.vertex_index(c, r), v10 = mesh.vertex_index(c + 1, r);
      const int v01 = mesh.vertex_index(c, r + 1), v11 = mesh.vertex_index(c + 1, r + 1);
      if (setup_triangle(mesh, sp, v00, v10, v11, &t)) per_triangle(t);
      if (setup_triangle(mesh, sp, v00, v11, v01, &t)) per_triangle(t);
    }
}

}  // namespace

void render_mesh_reference(const Image420& source, Size source_display, const WarpMesh& mesh, Image420& out,
                           RenderStats* stats) {
  const Size out_stored{out.width(), out.height()};
  const int64_t luma_pixels = int64_t{out_stored.width} * out_stored.height;
  if (stats) stats->uncovered_pixels = luma_pixels;
  if (out.empty() || source.empty() || source_display.width <= 0 || source_display.height <= 0 ||
      !mesh_is_valid(mesh))
    return;  // nothing drawn

  const Spaces sp = make_spaces(mesh, out_stored, Size{source.width(), source.height()}, source_display);
  const PlaneGrid luma = plane_grid(out_stored, 0), chroma = plane_grid(out_stored, 1);
  const int src_w[3] = {source.plane_width(0), source.plane_width(1), source.plane_width(2)};
  const int src_h[3] = {source.plane_height(0), source.plane_height(1), source.plane_height(2)};
  int64_t covered = 0;

  for_each_triangle(mesh, sp, [&](const Triangle& t) {
    int64_t hits = 0;
    rasterise(t, luma, [&](int i, int k) {
      const Vec2d s = t.source_at(luma.centre(i), luma.centre(k));
      out.row(0, k)[i] =
          sample_bilinear(source.data(0), source.stride(0), src_w[0], src_h[0], s.x - 0.5, s.y - 0.5);
      ++hits;
    });
    covered += t.sign * hits;
    rasterise(t, chroma, [&](int i, int k) {
      const Vec2d s = t.source_at(chroma.centre(i), chroma.centre(k));
      const double cx = s.x * 0.5 - 0.5, cy = s.y * 0.5 - 0.5;
      out.row(1, k)[i] = sample_bilinear(source.data(1), source.stride(1), src_w[1], src_h[1], cx, cy);
      out.row(2, k)[i] = sample_bilinear(source.data(2), source.stride(2), src_w[2], src_h[2], cx, cy);
    });
  });
  if (stats) stats->uncovered_pixels = luma_pixels - std::clamp<int64_t>(covered, 0, luma_pixels);
}

std::vector<int> render_coverage_count(const WarpMesh& mesh, Size out_stored, int plane) {
  const PlaneGrid g = plane_grid(out_stored, plane);
  std::vector<int> counts(static_cast<std::size_t>(std::max(0, g.width)) * std::max(0, g.height), 0);
  if (counts.empty() || !mesh_is_valid(mesh)) return counts;
  // The source side does not matter for coverage; any valid scale will do.
  const Spaces sp = make_spaces(mesh, out_stored, Size{1, 1}, Size{1, 1});
  for_each_triangle(mesh, sp, [&](const Triangle& t) {
    rasterise(t, g, [&](int i, int k) { ++counts[static_cast<std::size_t>(k) * g.width + i]; });
  });
  return counts;
}

}  // namespace sr
