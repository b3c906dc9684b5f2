#pragma once
// Internals shared by the plain reference renderer (render.cpp) and the fast
// one (render_fast.cpp): the triangle set-up, the coverage rule and the
// sampling formula. Both renderers call exactly these functions for
// everything that decides a pixel's value, so they agree bit for bit; what
// differs is only how they walk the pixels (per-pixel edge tests and int64
// coordinates in the reference, exact integer span walking, int32 stepping
// and AVX2 in the fast one). Not a public interface: include only from
// runtime/render*.cpp and tests.
//
// The algorithm, in units (docs/RENDER.md has the derivation):
//
// * Rasterisation: output stored luma pixels, vertices snapped to 1/256 px,
//   64-bit edge functions, top-left fill rule, samples tested at their
//   centre (odd-size last chroma column/row: see PlaneGrid).
//
// * Source coordinates: per triangle and plane an affine map from output
//   sample (i, k) to the source position of its centre, in 1/65536 of a
//   source sample of that plane (a continuous position: sample n covers
//   [n, n + 1)), as integers: x(i, k) = ax + bx (i - ia) + cx (k - ka), where
//   (ia, ka) is the top-left sample of the triangle's clipped bounding box.
//   The terms are rounded once per triangle from the double affine map, so
//   walking a row by adding bx gives exactly the same integers.
//
// * Filter: the average of the piecewise-constant source over the
//   axis-aligned box of size fx x fy centred there (the bounding box of the
//   output sample's footprint, |m00| + |m01| by |m10| + |m11| source samples,
//   at least 1 x 1 and at most kMaxFootprint). A 1 x 1 box over a
//   piecewise-constant source is exactly bilinear interpolation, so
//   enlargement is bilinear and shrinking is an area average, with no switch
//   between the two. Per axis the weights are the box's overlaps with the
//   samples it touches, 8-bit fixed point normalised to sum exactly 256;
//   the 2D weight is their product (16 bits), rounded to nearest at the end.
//   Taps outside the plane repeat the edge sample.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>

#include "platform/image.h"
#include "platform/mesh.h"
#include "runtime/render.h"

namespace sr::render_detail {

constexpr int kSubpixelBits = 8;  // vertex snapping: 1/256 output luma px
constexpr int64_t kSubpixelOne = int64_t{1} << kSubpixelBits;
constexpr double kSubpixelScale = static_cast<double>(kSubpixelOne);
constexpr double kMaxCoordinate = 1 << 20;  // stored pixels, either space
constexpr int kCoordBits = 16;              // fraction bits of source coordinates
constexpr int64_t kCoordOne = int64_t{1} << kCoordBits;
constexpr int kWeightBits = 8;              // per-axis weights sum to 256
constexpr int kWeightOne = 1 << kWeightBits;
constexpr int kMaxFootprint = 16;           // source samples per output sample per axis
constexpr int kMaxTaps = kMaxFootprint + 1;
// A steeper map only arises from sliver triangles; clamping it keeps every
// fixed-point product inside int64 (the positions are clamped to the plane
// anyway).
constexpr double kMaxSlope = 1 << 20;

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
  int64_t x[3], y[3];         // snapped output stored position, 1/256 px
  int64_t min_x, max_x, min_y, max_y;
  Vec2d origin;               // output stored position of vertex 0
  Vec2d source_origin;        // source stored position of vertex 0
  double m00, m01, m10, m11;  // d source / d output (stored luma px)
  int sign;                   // +1, or -1 when the mesh had it folded

  // Source stored luma position of the output stored luma point p.
  Vec2d source_at(double px, double py) const {
    const double dx = px - origin.x, dy = py - origin.y;
    return {source_origin.x + m00 * dx + m01 * dy, source_origin.y + m10 * dx + m11 * dy};
  }
};

// Builds the triangle of vertices i0, i1, i2 of `mesh`; false when it is
// degenerate once snapped, or has a non-finite or too distant vertex.
bool setup_triangle(const WarpMesh& mesh, const Spaces& sp, int i0, int i1, int i2, Triangle* t);

// The samples of one plane, in the output's stored luma coordinates.
struct PlaneGrid {
  int width = 0, height = 0;            // samples of the plane
  int luma_width = 0, luma_height = 0;  // the output's stored luma size
  int shift = 0;                        // 0 luma, 1 chroma

  // Fixed-point test coordinate of sample i along an axis of `luma_n` luma
  // pixels: the centre of the sample's footprint clipped to the image. For
  // every sample but the last chroma one of an odd axis this is the
  // sample's centre, (i + 0.5) 2^shift px.
  int64_t test_coordinate(int i, int luma_n) const {
    const int64_t lo = int64_t{i} << shift;
    const int64_t hi = std::min<int64_t>(lo + (int64_t{1} << shift), luma_n);
    return (lo + hi) * (kSubpixelOne / 2);
  }
  // True centre of sample i, in stored luma pixels: i + 0.5 or 2i + 1.
  double centre(int i) const { return (i + 0.5) * static_cast<double>(1 << shift); }
};

inline int64_t floor_div(int64_t a, int64_t b) {  // b > 0
  const int64_t q = a / b;
  return (a % b != 0 && a < 0) ? q - 1 : q;
}

// The samples of the plane the triangle's bounding box touches, clipped to
// the plane; false when none.
struct SampleBox {
  int i0, i1, k0, k1;  // inclusive
};
bool triangle_box(const Triangle& t, const PlaneGrid& g, SampleBox* box);

// The edge functions of a triangle with the top-left rule folded in: sample
// point p (1/256 px) is inside iff for every edge e,
// row_value(e, py) - dy[e] * px >= 0.
struct Edges {
  int64_t dx[3], dy[3], bias[3];
  int64_t row_value(const Triangle& t, int e, int64_t py) const {
    return dx[e] * (py - t.y[e]) + dy[e] * t.x[e] + bias[e];
  }
};
Edges triangle_edges(const Triangle& t);

// Per-axis box filter of one triangle and plane.
struct AxisFilter {
  int32_t width = kWeightOne;  // footprint in 1/256 source samples, >= 256
  // min(65534, 2 round(2^23 / width)): normalises the overlaps. Even, so
  // that (overlap * recip + 2^15) >> 16 == (overlap * (recip / 2) + 2^14)
  // >> 15, which vpmulhrsw computes in 16-bit lanes; 65534 for width 256,
  // which leaves every overlap (<= 256) unchanged.
  int32_t recip = 65534;
  int32_t taps = 2;            // samples the box can touch
  int64_t half = kCoordOne / 2;  // half the width, 1/65536 source samples
};
AxisFilter make_axis_filter(double extent);

// Source coordinates of one triangle on one plane (see the header comment).
struct PlaneMap {
  int64_t ax = 0, ay = 0, bx = 0, by = 0, cx = 0, cy = 0;
  int ia = 0, ka = 0;
  AxisFilter fx, fy;
  // Left and top edges of the filter box of sample (i, k), 1/65536 source
  // samples of the plane.
  int64_t left(int i, int k) const { return ax + bx * (i - ia) + cx * (k - ka) - fx.half; }
  int64_t top(int i, int k) const { return ay + by * (i - ia) + cy * (k - ka) - fy.half; }
};
PlaneMap make_plane_map(const Triangle& t, const PlaneGrid& g, const SampleBox& box);

// The weights of one axis for a box whose leading edge is at `edge`
// (1/65536 samples): taps first, first + 1, ... first + filter.taps - 1
// (not yet clamped to the plane), weights summing to exactly 256. Weight 0
// may be -1 or -2 for a wide box starting just before a sample boundary
// (rounding); the final clamp absorbs it.
struct AxisTaps {
  int64_t first = 0;
  int32_t weight[kMaxTaps] = {};
};
inline void axis_taps(int64_t edge, const AxisFilter& f, AxisTaps* out) {
  out->first = edge >> kCoordBits;  // floor (arithmetic shift, C++20)
  const int32_t t = static_cast<int32_t>((edge >> (kCoordBits - kWeightBits)) & (kWeightOne - 1));
  const int32_t end = t + f.width;  // the box is [t, end) in 1/256 of a sample from `first`
  int32_t rest = 0;
  for (int k = 1; k < f.taps; ++k) {
    const int32_t overlap = std::clamp(end - k * kWeightOne, 0, kWeightOne);
    out->weight[k] = (overlap * f.recip + (1 << 15)) >> 16;
    rest += out->weight[k];
  }
  out->weight[0] = kWeightOne - rest;
}

// The filtered value of a plane (w x h samples) for the box with edges
// (left, top), in 1/65536 samples: the reference formula.
inline uint8_t sample_box(const uint8_t* base, int stride, int w, int h, int64_t left, int64_t top,
                          const AxisFilter& fx, const AxisFilter& fy) {
  AxisTaps tx, ty;
  axis_taps(left, fx, &tx);
  axis_taps(top, fy, &ty);
  int64_t sum = 0;
  for (int l = 0; l < fy.taps; ++l) {
    const int64_t row = std::clamp<int64_t>(ty.first + l, 0, h - 1);
    const uint8_t* r = base + row * stride;
    int32_t horizontal = 0;
    for (int k = 0; k < fx.taps; ++k) horizontal += tx.weight[k] * r[std::clamp<int64_t>(tx.first + k, 0, w - 1)];
    sum += int64_t{ty.weight[l]} * horizontal;
  }
  return static_cast<uint8_t>(std::clamp<int64_t>((sum + (1 << 15)) >> 16, 0, 255));
}

bool mesh_is_valid(const WarpMesh& mesh);
Spaces make_spaces(const WarpMesh& mesh, Size out_stored, Size source_stored, Size source_display);
PlaneGrid plane_grid(Size out_stored, int plane);

// Test aid: the fast renderer with a chosen set of kernels. kPortable: no
// vector code; kAvx2: the AVX2 kernels (when the CPU has AVX2); kBest: what
// render_mesh and Renderer use (the AVX-512 kernels when the CPU has
// AVX-512 F/VL/BW/DQ, else AVX2). All give the same bits. False when the
// CPU lacks AVX2 for kAvx2 (the portable path ran instead). Allocates.
enum class Kernels { kPortable, kAvx2, kBest };
bool render_mesh_kernels(const Image420& source, Size source_display, const WarpMesh& mesh, Image420& out,
                         RenderStats* stats, Kernels kernels);

// Calls per_triangle(t) for both triangles of every quad, row by row: the
// drawing order, which decides the colour of a pixel a fold draws twice.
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

}  // namespace sr::render_detail
