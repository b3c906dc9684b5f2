#include "runtime/render.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>

#include "runtime/render_internal.h"

// The reference renderer and the pieces of the algorithm both renderers
// share. Conventions (render.h, render_internal.h, mesh.h):
//
// * Spaces. Rasterisation runs in the output eye's stored luma pixels: a
//   warped point w maps to ((w.x - crop.x) * out_stored_w / crop.width,
//   (w.y - crop.y) * out_stored_h / crop.height), so stored pixel (u, v) is
//   centred at (u + 0.5, v + 0.5), i.e. at the warped display point
//   crop + ((u + 0.5) * display_w / stored_w, (v + 0.5) * display_h /
//   stored_h). Source vertices are taken to the source's stored luma pixels:
//   s * (source.width() / source_display.width, ...). A chroma plane's
//   source position is the luma one halved (chroma sample j covers luma
//   [2j, 2j + 2)); chroma sample (j, k) of the output is centred at stored
//   luma position (2j + 1, 2k + 1).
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
// * The affine map output -> source is computed in double from the
//   unsnapped vertices (so snapping never perturbs the colours), then
//   rounded once per triangle and plane to 1/65536 of a source sample
//   (PlaneMap): an identity mesh copies bit exactly and an integer
//   translation shifts exactly.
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
namespace render_detail {
namespace {

bool usable(double v) { return std::isfinite(v) && std::fabs(v) <= kMaxCoordinate; }

}  // namespace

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
  const auto slope = [](double m) { return std::clamp(m, -kMaxSlope, kMaxSlope); };
  t->m00 = slope((f1.x * e2.y - f2.x * e1.y) / det);
  t->m01 = slope((f2.x * e1.x - f1.x * e2.x) / det);
  t->m10 = slope((f1.y * e2.y - f2.y * e1.y) / det);
  t->m11 = slope((f2.y * e1.x - f1.y * e2.x) / det);
  t->origin = o[0];
  t->source_origin = s[0];
  return true;
}

bool triangle_box(const Triangle& t, const PlaneGrid& g, SampleBox* box) {
  const int64_t footprint = kSubpixelOne << g.shift;
  box->i0 = static_cast<int>(std::max<int64_t>(0, floor_div(t.min_x, footprint)));
  box->i1 = static_cast<int>(std::min<int64_t>(g.width - 1, floor_div(t.max_x, footprint)));
  box->k0 = static_cast<int>(std::max<int64_t>(0, floor_div(t.min_y, footprint)));
  box->k1 = static_cast<int>(std::min<int64_t>(g.height - 1, floor_div(t.max_y, footprint)));
  return box->i0 <= box->i1 && box->k0 <= box->k1;
}

Edges triangle_edges(const Triangle& t) {
  // Edge a -> b: E(p) = dx (py - ay) - dy (px - ax), positive inside. A
  // sample exactly on the edge belongs to the triangle when the edge is a
  // top edge (horizontal, interior below: dy == 0, dx > 0) or a left edge
  // (interior to its right: dy < 0); the triangle across the edge traverses
  // it the other way round and so gets the opposite answer.
  Edges e;
  for (int k = 0; k < 3; ++k) {
    const int a = k, b = (k + 1) % 3;
    e.dx[k] = t.x[b] - t.x[a];
    e.dy[k] = t.y[b] - t.y[a];
    const bool top_left = e.dy[k] < 0 || (e.dy[k] == 0 && e.dx[k] > 0);
    e.bias[k] = top_left ? 0 : -1;  // inside iff E + bias >= 0
  }
  return e;
}

AxisFilter make_axis_filter(double extent) {
  AxisFilter f;
  // NaN cannot reach here (finite vertices, clamped slopes); the clamp keeps
  // the box between one sample (bilinear) and kMaxFootprint.
  const double w = std::clamp(extent * kWeightOne, double{kWeightOne}, double{kMaxFootprint * kWeightOne});
  f.width = static_cast<int32_t>(std::lround(w));
  // Capped at 65534 (width 256) so that recip / 2 fits int16; for
  // overlaps <= 256 that still gives (overlap * 65534 + 2^15) >> 16 ==
  // overlap, the exact bilinear weight.
  f.recip = static_cast<int32_t>(std::min<int64_t>(65534, 2 * (((int64_t{1} << 23) + f.width / 2) / f.width)));
  // Tap k is touched when k * 256 < t + width for some t <= 255.
  f.taps = (kWeightOne - 2 + f.width) / kWeightOne + 1;
  f.half = int64_t{f.width} << (kCoordBits - kWeightBits - 1);
  return f;
}

PlaneMap make_plane_map(const Triangle& t, const PlaneGrid& g, const SampleBox& box) {
  PlaneMap m;
  m.ia = box.i0;
  m.ka = box.k0;
  // One output sample of the plane is 2^shift luma px, one source sample
  // 2^shift luma px too: the plane's map has the luma map's slopes.
  const double plane_scale = 1.0 / (1 << g.shift);
  const Vec2d a = t.source_at(g.centre(box.i0), g.centre(box.k0));
  const auto fixed = [](double v) { return std::llround(v * static_cast<double>(kCoordOne)); };
  m.ax = fixed(a.x * plane_scale);
  m.ay = fixed(a.y * plane_scale);
  m.bx = fixed(t.m00);
  m.cx = fixed(t.m01);
  m.by = fixed(t.m10);
  m.cy = fixed(t.m11);
  // The output sample's footprint (a unit square) maps to a parallelogram
  // of this bounding box in source samples.
  m.fx = make_axis_filter(std::fabs(t.m00) + std::fabs(t.m01));
  m.fy = make_axis_filter(std::fabs(t.m10) + std::fabs(t.m11));
  return m;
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

}  // namespace render_detail

namespace {

using namespace render_detail;

// Calls visit(i, k) for every sample (i, k) of the plane the triangle
// covers: the edge functions tested sample by sample.
template <class Visit>
void rasterise(const Triangle& t, const PlaneGrid& g, Visit&& visit) {
  SampleBox box;
  if (!triangle_box(t, g, &box)) return;
  const Edges e = triangle_edges(t);
  for (int k = box.k0; k <= box.k1; ++k) {
    const int64_t py = g.test_coordinate(k, g.luma_height);
    int64_t row[3];
    for (int j = 0; j < 3; ++j) row[j] = e.row_value(t, j, py);
    for (int i = box.i0; i <= box.i1; ++i) {
      const int64_t px = g.test_coordinate(i, g.luma_width);
      if (row[0] - e.dy[0] * px >= 0 && row[1] - e.dy[1] * px >= 0 && row[2] - e.dy[2] * px >= 0) visit(i, k);
    }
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
  int64_t covered = 0;

  for_each_triangle(mesh, sp, [&](const Triangle& t) {
    for (int plane = 0; plane < 2; ++plane) {
      const PlaneGrid& g = plane == 0 ? luma : chroma;
      SampleBox box;
      if (!triangle_box(t, g, &box)) continue;
      const PlaneMap map = make_plane_map(t, g, box);
      int64_t hits = 0;
      rasterise(t, g, [&](int i, int k) {
        const int64_t left = map.left(i, k), top = map.top(i, k);
        for (int p = plane; p < (plane == 0 ? 1 : 3); ++p)
          out.row(p, k)[i] = sample_box(source.data(p), source.stride(p), source.plane_width(p),
                                        source.plane_height(p), left, top, map.fx, map.fy);
        ++hits;
      });
      if (plane == 0) covered += t.sign * hits;
    }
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
