// The fast renderer (render.h): the reference algorithm, walked by rows.
//
// What makes it fast, and why it still gives the reference's bits:
//
// * Rasterisation by spans. Per triangle row, each edge function's
//   inequality E(i) >= 0 is solved for i exactly: i <= floor(N / D) or
//   i >= -floor(N / D), N and D integers, the floor stepped from row to row
//   by an exact integer DDA (quotient and remainder), so the span holds
//   exactly the samples the reference's per-sample test accepts.
//
// * Batches walked row by row. The triangles of one mesh row (up to 64, in
//   the reference's drawing order) are walked together, output row by
//   output row, so source and output are read and written as streams.
//
// * A row stream (vector path). For each output row, stage A walks the
//   batch's spans in drawing order and writes, per covered sample, its box
//   edges (int32, 1/65536 source samples, stepped by the triangle's slopes:
//   the same integers the reference computes in int64, as a per-triangle
//   range check guarantees) and its filter parameters into row arrays, a
//   later triangle overwriting an earlier one exactly as its drawing would.
//   Stage B then filters the whole row in groups of 8 samples with AVX2,
//   every lane with its own parameters: no per-span start-up, no partial
//   group per span. A box of at most 4 x 4 taps (shrink <= 3) is filtered
//   by the vector code: when the 4 lanes of each half start within 12
//   source bytes and one row of each other (a near-axis-aligned warp),
//   each box row is one 16-byte load per half spread to the lanes by
//   vpshufb, and lanes starting a row lower take their weights a row later;
//   otherwise a 32-bit gather per box row fetches each lane's 4 taps. The
//   weights are sample_box's integers (vpmulhrsw computes its rounding
//   exactly, see AxisFilter::recip). Groups whose taps must be clamped at
//   the left or right edge, and triangles beyond the vector limits, use
//   sample_box itself. The U and V planes share coordinates and weights.
//
// * Dispatch: AVX2 when the CPU has it (function-level target attribute,
//   so the rest of the project keeps the baseline ISA), else the portable
//   path (the same batches, spans filtered by sample_box); both give the
//   same bits by construction, and a test checks it.
#include <immintrin.h>

#include <algorithm>
#include <cstdint>
#include <cstring>

#include "runtime/render.h"
#include "runtime/render_internal.h"

namespace sr {
namespace {

using namespace render_detail;

// Walks a triangle's rows top to bottom, giving for each row the samples
// lo..hi it covers: exactly the samples render_mesh_reference's per-sample
// test accepts (rasterise() in render.cpp). Sample i of the row is inside
// edge j iff N_j >= dy_j * pitch * i, N_j = row_value - dy_j * offset, so
// i <= floor(N / D) for dy > 0, i >= -floor(N / D) for dy < 0
// (D = |dy| pitch), N >= 0 for dy == 0; the floors are stepped from row to
// row by an exact integer DDA (quotient and remainder).
struct SpanWalker {
  const Triangle* t;
  const PlaneGrid* g;
  SampleBox box;
  Edges e;
  int64_t pitch, offset, special_px, regular_i1;
  bool odd_rows, special_col;
  int next_k;  // the row next() expects
  int64_t n[3], q[3], r[3], d[3], dq[3], dr[3];

  void init(const Triangle& tri, const PlaneGrid& grid, const SampleBox& b) {
    t = &tri;
    g = &grid;
    box = b;
    e = triangle_edges(tri);
    pitch = kSubpixelOne << grid.shift;  // between sample centres, 1/256 luma px
    offset = pitch / 2;                  // centre of sample 0
    // The last sample of an odd chroma axis is tested off its centre.
    odd_rows = (int64_t{grid.height} << grid.shift) > grid.luma_height;
    special_col = (int64_t{grid.width} << grid.shift) > grid.luma_width && b.i1 == grid.width - 1;
    special_px = grid.test_coordinate(grid.width - 1, grid.luma_width);
    regular_i1 = special_col ? b.i1 - 1 : b.i1;
    for (int j = 0; j < 3; ++j) {
      d[j] = (e.dy[j] < 0 ? -e.dy[j] : e.dy[j]) * pitch;
      dq[j] = dr[j] = q[j] = r[j] = 0;  // stay 0 for a horizontal edge
      if (d[j] != 0) {
        const int64_t dn = e.dx[j] * pitch;  // N's change from one row to the next
        dq[j] = floor_div(dn, d[j]);
        dr[j] = dn - dq[j] * d[j];
      }
    }
    next_k = b.k0;
  }

  // Row k (called for k = box.k0, box.k0 + 1, ... in turn): the regular
  // span [*lo, *hi] (empty when lo > hi), and whether the special last
  // column is covered too.
  void row(int k, int64_t* lo, int64_t* hi, bool* special) {
    const int64_t py = g->test_coordinate(k, g->luma_height);
    if (k == box.k0 || (odd_rows && k == g->height - 1)) {
      for (int j = 0; j < 3; ++j) {
        n[j] = e.row_value(*t, j, py) - e.dy[j] * offset;
        if (d[j] != 0) {
          q[j] = floor_div(n[j], d[j]);
          r[j] = n[j] - q[j] * d[j];
        }
      }
    } else {
      // Branch-free: the carry is as good as random for a sloped edge.
      for (int j = 0; j < 3; ++j) {
        r[j] += dr[j];
        const int64_t carry = r[j] >= d[j];
        q[j] += dq[j] + carry;
        r[j] -= d[j] & -carry;
        n[j] += e.dx[j] * pitch;  // used by horizontal edges only
      }
    }
    next_k = k + 1;
    int64_t l = box.i0, h = regular_i1;
    bool outside = false;
    for (int j = 0; j < 3; ++j) {
      h = std::min(h, e.dy[j] > 0 ? q[j] : h);
      l = std::max(l, e.dy[j] < 0 ? -q[j] : l);
      outside = outside || (e.dy[j] == 0 && n[j] < 0);  // a horizontal edge with the row outside
    }
    *lo = l;
    *hi = outside ? l - 1 : h;
    *special = false;
    if (special_col) {  // tested directly, as the reference does
      bool in = true;
      for (int j = 0; j < 3; ++j) in = in && e.row_value(*t, j, py) - e.dy[j] * special_px >= 0;
      *special = in;
    }
  }
};

struct PlaneSource {
  const uint8_t* base;
  int stride, width, height;
};

// Samples with box edges left0 + s bx, top0 + s by (s = 0..count-1) of 1
// (luma) or 2 (U, V) planes sharing the map, through sample_box.
struct SpanJob {
  const PlaneSource* src;  // nplanes of them, all the same size and stride
  uint8_t* dst[2];
  int nplanes;
  int count;
  int64_t left0, top0, bx, by;
  const AxisFilter* fx;
  const AxisFilter* fy;
};

void span_scalar(const SpanJob& job) {
  int64_t left = job.left0, top = job.top0;
  for (int s = 0; s < job.count; ++s, left += job.bx, top += job.by)
    for (int p = 0; p < job.nplanes; ++p) {
      const PlaneSource& src = job.src[p];
      job.dst[p][s] = sample_box(src.base, src.stride, src.width, src.height, left, top, *job.fx, *job.fy);
    }
}

// The AxisFilter of a box width (as make_axis_filter builds it).
AxisFilter filter_of_width(int32_t width, int32_t recip) {
  AxisFilter f;
  f.width = width;
  f.recip = recip;
  f.taps = (kWeightOne - 2 + width) / kWeightOne + 1;
  f.half = int64_t{width} << (kCoordBits - kWeightBits - 1);
  return f;
}

// The row stream of one output row (see the header comment): per sample
// of the row, box edges and filter parameters, and whether a vector-drawn
// triangle covers it. Arrays of `capacity` (plane width + 8) entries.
struct RowStream {
  int32_t* left;
  int32_t* top;
  int32_t* width_x;  // AxisFilter::width
  int32_t* recip_x;  // AxisFilter::recip / 2 in both 16-bit halves
  int32_t* width_y;
  int32_t* recip_y;
  int32_t* covered;  // -1 or 0; all 0 between rows
};

#define SR_AVX2 __attribute__((target("avx2")))

// Stage A for one span of a vector-drawn triangle: samples lo..lo+n-1.
SR_AVX2 void stream_span(const RowStream& s, int lo, int n, int32_t left0, int32_t top0, int32_t bx, int32_t by,
                         const AxisFilter& fx, const AxisFilter& fy) {
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  __m256i left = _mm256_add_epi32(_mm256_set1_epi32(left0), _mm256_mullo_epi32(lane, _mm256_set1_epi32(bx)));
  __m256i top = _mm256_add_epi32(_mm256_set1_epi32(top0), _mm256_mullo_epi32(lane, _mm256_set1_epi32(by)));
  const __m256i step_x = _mm256_set1_epi32(bx * 8), step_y = _mm256_set1_epi32(by * 8);
  const __m256i wx = _mm256_set1_epi32(fx.width), wy = _mm256_set1_epi32(fy.width);
  const __m256i rx = _mm256_set1_epi16(static_cast<int16_t>(fx.recip / 2));
  const __m256i ry = _mm256_set1_epi16(static_cast<int16_t>(fy.recip / 2));
  int x = 0;
  for (; x + 8 <= n; x += 8) {
    const int i = lo + x;
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(s.left + i), left);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(s.top + i), top);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(s.width_x + i), wx);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(s.recip_x + i), rx);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(s.width_y + i), wy);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(s.recip_y + i), ry);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(s.covered + i), _mm256_set1_epi32(-1));
    left = _mm256_add_epi32(left, step_x);
    top = _mm256_add_epi32(top, step_y);
  }
  if (x < n) {  // the rest, without touching samples past the span
    const int i = lo + x;
    const __m256i mask = _mm256_cmpgt_epi32(_mm256_set1_epi32(n - x), lane);
    _mm256_maskstore_epi32(s.left + i, mask, left);
    _mm256_maskstore_epi32(s.top + i, mask, top);
    _mm256_maskstore_epi32(s.width_x + i, mask, wx);
    _mm256_maskstore_epi32(s.recip_x + i, mask, rx);
    _mm256_maskstore_epi32(s.width_y + i, mask, wy);
    _mm256_maskstore_epi32(s.recip_y + i, mask, ry);
    _mm256_maskstore_epi32(s.covered + i, mask, mask);
  }
}

// Horizontal taps of 8 lanes from one box row: `bytes` holds per lane the
// 4 source bytes from its first tap on; vpmaddwd with the lane's 16-bit
// weights and a horizontal add give one 32-bit sum per lane, in lane order.
SR_AVX2 inline __m256i horizontal(__m256i bytes, __m256i wlo, __m256i whi) {
  const __m256i zero = _mm256_setzero_si256();
  const __m256i lo = _mm256_madd_epi16(_mm256_unpacklo_epi8(bytes, zero), wlo);
  const __m256i hi = _mm256_madd_epi16(_mm256_unpackhi_epi8(bytes, zero), whi);
  return _mm256_hadd_epi32(lo, hi);
}

// The x weights of 8 lanes in the byte order of the fetched taps (wlo for
// lanes 0, 1 | 4, 5, whi for 2, 3 | 6, 7), computed as axis_taps does but
// with taps 1 and 2 side by side in the 16-bit halves of each lane.
template <int NX>
SR_AVX2 inline void x_weights(__m256i left, __m256i width, __m256i recip_half, __m256i* wlo, __m256i* whi) {
  const __m256i zero = _mm256_setzero_si256();
  const __m256i t = _mm256_and_si256(_mm256_srli_epi32(left, kCoordBits - kWeightBits), _mm256_set1_epi32(kWeightOne - 1));
  const __m256i end = _mm256_add_epi32(t, width);  // <= 1023
  __m256i p12 = _mm256_or_si256(end, _mm256_slli_epi32(end, 16));
  p12 = _mm256_sub_epi16(p12, _mm256_set1_epi32(kWeightOne | (2 * kWeightOne) << 16));
  p12 = _mm256_min_epi16(_mm256_max_epi16(p12, zero), _mm256_set1_epi16(kWeightOne));
  p12 = _mm256_mulhrs_epi16(p12, recip_half);
  __m256i sum = _mm256_madd_epi16(p12, _mm256_set1_epi16(1));  // w1 + w2
  __m256i w23 = _mm256_srli_epi32(p12, 16);
  if (NX == 4) {
    __m256i o3 = _mm256_sub_epi32(end, _mm256_set1_epi32(3 * kWeightOne));
    o3 = _mm256_min_epi32(_mm256_max_epi32(o3, zero), _mm256_set1_epi32(kWeightOne));
    o3 = _mm256_mulhrs_epi16(o3, recip_half);  // the high half is 0
    sum = _mm256_add_epi32(sum, o3);
    w23 = _mm256_or_si256(w23, _mm256_slli_epi32(o3, 16));
  }
  const __m256i w0 = _mm256_sub_epi32(_mm256_set1_epi32(kWeightOne), sum);
  const __m256i w01 = _mm256_blend_epi16(w0, _mm256_slli_epi32(p12, 16), 0xAA);
  *wlo = _mm256_unpacklo_epi32(w01, w23);
  *whi = _mm256_unpackhi_epi32(w01, w23);
}

// The y weights of 8 lanes, one 32-bit vector per tap.
template <int NY>
SR_AVX2 inline void y_weights(__m256i top, __m256i width, __m256i recip_half, __m256i* w) {
  const __m256i zero = _mm256_setzero_si256();
  const __m256i t = _mm256_and_si256(_mm256_srli_epi32(top, kCoordBits - kWeightBits), _mm256_set1_epi32(kWeightOne - 1));
  const __m256i end = _mm256_add_epi32(t, width);
  __m256i sum = zero;
  for (int k = 1; k < NY; ++k) {
    // For 2 taps the width is 256 or 257 and end - 256 is already in [0, 256].
    __m256i o = _mm256_sub_epi32(end, _mm256_set1_epi32(k * kWeightOne));
    if (NY > 2) o = _mm256_min_epi32(_mm256_max_epi32(o, zero), _mm256_set1_epi32(kWeightOne));
    o = _mm256_mulhrs_epi16(o, recip_half);  // the high half is 0
    w[k] = o;
    sum = _mm256_add_epi32(sum, o);
  }
  w[0] = _mm256_sub_epi32(_mm256_set1_epi32(kWeightOne), sum);
}

// Rounds and clamps 8 lane sums (1/65536 code values) to bytes, in lane order.
SR_AVX2 inline __m128i pack_lanes(__m256i acc) {
  const __m256i v = _mm256_srai_epi32(acc, 16);
  const __m256i v16 = _mm256_packus_epi32(v, v);     // [0..3 0..3 | 4..7 4..7], clamped below at 0
  const __m256i v8 = _mm256_packus_epi16(v16, v16);  // and above at 255
  return _mm_unpacklo_epi32(_mm256_castsi256_si128(v8), _mm256_extracti128_si256(v8, 1));
}



// Minimum over each half (4 lanes), broadcast within the half.
SR_AVX2 inline __m256i half_min(__m256i v) {
  v = _mm256_min_epi32(v, _mm256_shuffle_epi32(v, 0xB1));
  return _mm256_min_epi32(v, _mm256_shuffle_epi32(v, 0x4E));
}

// Stage B: filters samples x_begin..x_end-1 of the row stream into the
// covered samples of dst (NP planes). NX, NY: the most taps of any
// triangle in the row (2..4); lanes with fewer get zero weights for the
// rest, as in sample_box.
template <int NX, int NY, int NP>
SR_AVX2 void filter_row(const RowStream& s, int x_begin, int x_end, const PlaneSource* src, uint8_t* const* dst) {
  const PlaneSource& s0 = src[0];
  const __m256i zero = _mm256_setzero_si256();
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256i round = _mm256_set1_epi32(1 << 15);
  const __m256i byte_ramp = _mm256_set1_epi32(0x03020100), byte_splat = _mm256_set1_epi32(0x01010101);
  const __m256i max_rel = _mm256_set1_epi32(12), one = _mm256_set1_epi32(1);
  const __m256i last_i0 = _mm256_set1_epi32(s0.width - 4), last_row_v = _mm256_set1_epi32(s0.height - 1);
  const __m256i stride_v = _mm256_set1_epi32(s0.stride);
  const int last_base = s0.width - 16;  // a 16-byte row load stays in the row
  const int last_row = s0.height - 1;
  const std::ptrdiff_t stride = s0.stride;

  for (int x = x_begin; x < x_end; x += 8) {
    const __m256i active = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(s.covered + x));
    if (_mm256_testz_si256(active, active)) continue;
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(s.covered + x), zero);  // ready for the next row
    const uint32_t cov = static_cast<uint32_t>(_mm256_movemask_ps(_mm256_castsi256_ps(active)));  // bit per lane
    const int n = std::min(8, x_end - x);
    __m256i left = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(s.left + x));
    __m256i top = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(s.top + x));
    __m256i wx = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(s.width_x + x));
    __m256i rx = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(s.recip_x + x));
    __m256i wy = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(s.width_y + x));
    __m256i ry = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(s.recip_y + x));
    if (cov != 0xFF) {
      // Lanes no vector triangle covers hold stale values: give them the
      // first covered lane's, so they neither fault nor spoil the checks.
      const int first = __builtin_ctz(cov);
      const __m256i idx = _mm256_blendv_epi8(_mm256_set1_epi32(first), lane, active);
      left = _mm256_permutevar8x32_epi32(left, idx);
      top = _mm256_permutevar8x32_epi32(top, idx);
      wx = _mm256_permutevar8x32_epi32(wx, idx);
      rx = _mm256_permutevar8x32_epi32(rx, idx);
      wy = _mm256_permutevar8x32_epi32(wy, idx);
      ry = _mm256_permutevar8x32_epi32(ry, idx);
    }
    const __m256i i0 = _mm256_srai_epi32(left, kCoordBits), j0 = _mm256_srai_epi32(top, kCoordBits);
    const __m256i imin = half_min(i0), jmin = half_min(j0);
    const __m256i rel = _mm256_sub_epi32(i0, imin), jd = _mm256_sub_epi32(j0, jmin);
    const int base_lo = _mm256_cvtsi256_si32(imin), base_hi = _mm256_extract_epi32(imin, 4);
    const int j_lo = _mm256_cvtsi256_si32(jmin), j_hi = _mm256_extract_epi32(jmin, 4);
    const __m256i far = _mm256_or_si256(_mm256_cmpgt_epi32(rel, max_rel), _mm256_cmpgt_epi32(jd, one));
    const bool rows_ok = _mm256_testz_si256(far, far) && base_lo >= 0 && base_hi >= 0 && base_lo <= last_base &&
                         base_hi <= last_base;

    __m256i result[NP];
    if (!rows_ok) {
      const __m256i outside = _mm256_or_si256(_mm256_cmpgt_epi32(zero, i0), _mm256_cmpgt_epi32(i0, last_i0));
      if (!_mm256_testz_si256(outside, outside)) {
        // Taps beyond the left or right edge: the reference formula clamps them.
        alignas(32) int32_t l[8], t[8], fw[8], fr[8], gw[8], gr[8];
        _mm256_store_si256(reinterpret_cast<__m256i*>(l), left);
        _mm256_store_si256(reinterpret_cast<__m256i*>(t), top);
        _mm256_store_si256(reinterpret_cast<__m256i*>(fw), wx);
        _mm256_store_si256(reinterpret_cast<__m256i*>(fr), rx);
        _mm256_store_si256(reinterpret_cast<__m256i*>(gw), wy);
        _mm256_store_si256(reinterpret_cast<__m256i*>(gr), ry);
        for (int k = 0; k < n; ++k) {
          if (((cov >> k) & 1) == 0) continue;
          const AxisFilter fx = filter_of_width(fw[k], 2 * (fr[k] & 0xFFFF));
          const AxisFilter fy = filter_of_width(gw[k], 2 * (gr[k] & 0xFFFF));
          for (int p = 0; p < NP; ++p)
            dst[p][x + k] = sample_box(src[p].base, src[p].stride, src[p].width, src[p].height, l[k], t[k], fx, fy);
        }
        continue;
      }
    }
    __m256i wlo, whi, wyk[NY];
    x_weights<NX>(left, wx, rx, &wlo, &whi);
    y_weights<NY>(top, wy, ry, wyk);
    if (rows_ok) {
      // Each half loads 16 bytes of a box row from its leftmost first tap;
      // lane byte k takes byte (its first tap - base) + k. Lanes whose box
      // starts a row below their half's first row take their weights a row
      // later; rows past the second whose weight is 0 in every lane add
      // nothing and are skipped.
      const __m256i control = _mm256_add_epi32(_mm256_mullo_epi32(rel, byte_splat), byte_ramp);
      const __m256i lower = _mm256_cmpeq_epi32(jd, one);
      __m256i wrow[NY + 1];
      int rows;
      if (_mm256_testz_si256(lower, lower)) {
        for (int r = 0; r < NY; ++r) wrow[r] = wyk[r];
        rows = NY;
      } else {
        for (int r = 0; r <= NY; ++r) {
          const __m256i own = r < NY ? wyk[r] : zero, shifted = r > 0 ? wyk[r - 1] : zero;
          wrow[r] = _mm256_blendv_epi8(own, shifted, lower);
        }
        rows = NY + 1;
      }
      while (rows > 2 && _mm256_testz_si256(wrow[rows - 1], wrow[rows - 1])) --rows;
      for (int p = 0; p < NP; ++p) {
        __m256i acc = round;
        for (int r = 0; r < rows; ++r) {
          const uint8_t* row_lo = src[p].base + std::clamp(j_lo + r, 0, last_row) * stride;
          const uint8_t* row_hi = src[p].base + std::clamp(j_hi + r, 0, last_row) * stride;
          const __m256i raw = _mm256_loadu2_m128i(reinterpret_cast<const __m128i*>(row_hi + base_hi),
                                                  reinterpret_cast<const __m128i*>(row_lo + base_lo));
          acc = _mm256_add_epi32(acc, _mm256_mullo_epi32(horizontal(_mm256_shuffle_epi8(raw, control), wlo, whi), wrow[r]));
        }
        result[p] = acc;
      }
    } else {
      // Scattered boxes: a 32-bit gather of each lane's 4 taps per box row.
      __m256i index[NY];
      for (int r = 0; r < NY; ++r) {
        const __m256i row = _mm256_min_epi32(_mm256_max_epi32(_mm256_add_epi32(j0, _mm256_set1_epi32(r)), zero), last_row_v);
        index[r] = _mm256_add_epi32(_mm256_mullo_epi32(row, stride_v), i0);
      }
      for (int p = 0; p < NP; ++p) {
        const int* base = reinterpret_cast<const int*>(src[p].base);
        __m256i acc = round;
        for (int r = 0; r < NY; ++r) {
          const __m256i g = _mm256_i32gather_epi32(base, index[r], 1);
          acc = _mm256_add_epi32(acc, _mm256_mullo_epi32(horizontal(g, wlo, whi), wyk[r]));
        }
        result[p] = acc;
      }
    }
    // Only covered samples change.
    const __m256i keep16 = _mm256_packs_epi32(active, active);  // [0..3 0..3 | 4..7 4..7]
    const __m256i keep8 = _mm256_packs_epi16(keep16, keep16);
    const __m128i keep = _mm_xor_si128(
        _mm_unpacklo_epi32(_mm256_castsi256_si128(keep8), _mm256_extracti128_si256(keep8, 1)), _mm_set1_epi8(-1));
    for (int p = 0; p < NP; ++p) {
      uint8_t* d = dst[p] + x;
      __m128i old;
      if (n == 8) {
        old = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(d));
        _mm_storel_epi64(reinterpret_cast<__m128i*>(d), _mm_blendv_epi8(pack_lanes(result[p]), old, keep));
      } else {
        alignas(16) uint8_t tmp[16] = {};
        std::memcpy(tmp, d, static_cast<std::size_t>(n));
        old = _mm_load_si128(reinterpret_cast<const __m128i*>(tmp));
        _mm_store_si128(reinterpret_cast<__m128i*>(tmp), _mm_blendv_epi8(pack_lanes(result[p]), old, keep));
        std::memcpy(d, tmp, static_cast<std::size_t>(n));
      }
    }
  }
}

using RowFilter = void (*)(const RowStream&, int, int, const PlaneSource*, uint8_t* const*);

template <int NP>
RowFilter pick_row_filter(int nx, int ny) {
  static constexpr RowFilter table[3][3] = {
      {filter_row<2, 2, NP>, filter_row<2, 3, NP>, filter_row<2, 4, NP>},
      {filter_row<3, 2, NP>, filter_row<3, 3, NP>, filter_row<3, 4, NP>},
      {filter_row<4, 2, NP>, filter_row<4, 3, NP>, filter_row<4, 4, NP>},
  };
  return table[nx - 2][ny - 2];
}

bool cpu_has_avx2() {
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
}

// True when every box edge of the triangle's sample box fits int32 with
// room to spare (stage A steps them in int32, 8 lanes past a span).
bool fits_int32(const PlaneMap& m, const SampleBox& box) {
  constexpr int64_t kLimit = int64_t{1} << 30;
  if (std::abs(m.bx) > (int64_t{1} << 26) || std::abs(m.by) > (int64_t{1} << 26)) return false;
  const int is[2] = {box.i0, box.i1 + 8}, ks[2] = {box.k0, box.k1};
  for (int i : is)
    for (int k : ks)
      if (std::abs(m.left(i, k)) > kLimit || std::abs(m.top(i, k)) > kLimit) return false;
  return true;
}

// Triangles are drawn in batches: up to kBatch consecutive triangles (in
// the reference's drawing order) of one mesh row, walked output row by
// output row, each row through the batch in drawing order, so the last
// writer of a sample two triangles claim (a fold) is the reference's.
// Fixed size, on the stack (about 40 KB).
constexpr int kBatch = 64;

struct BatchEntry {
  Triangle t;
  SampleBox box[2];  // per plane group (luma, chroma); empty: i0 > i1
  PlaneMap map[2];
  bool vector[2];    // drawn through the row stream
};

class Batcher {
 public:
  // `streams`: the row stream for luma and chroma, or null for the
  // portable path.
  Batcher(const Image420& source, Image420& out, const RowStream* streams) : out_(out), streams_(streams) {
    const Size out_stored{out.width(), out.height()};
    grids_[0] = plane_grid(out_stored, 0);
    grids_[1] = plane_grid(out_stored, 1);
    for (int p = 0; p < Image420::kPlanes; ++p)
      planes_[p] = {source.data(p), source.stride(p), source.plane_width(p), source.plane_height(p)};
  }

  void add(const Triangle& t) {
    BatchEntry& b = entries_[count_++];
    b.t = t;
    for (int group = 0; group < 2; ++group) {
      const PlaneGrid& g = grids_[group];
      b.vector[group] = false;
      if (!triangle_box(b.t, g, &b.box[group])) {
        b.box[group] = SampleBox{0, -1, 0, -1};
        continue;
      }
      b.map[group] = make_plane_map(b.t, g, b.box[group]);
      const PlaneMap& m = b.map[group];
      b.vector[group] = streams_ && m.fx.taps <= 4 && m.fy.taps <= 4 && planes_[group].width >= 4 &&
                        fits_int32(m, b.box[group]);
    }
    if (count_ == kBatch) flush();
  }

  void flush() {
    for (int group = 0; group < 2; ++group) draw(group);
    count_ = 0;
  }

  int64_t covered() const { return covered_; }

 private:
  void draw(int group) {
    const PlaneGrid& g = grids_[group];
    int k_begin = g.height, k_end = -1;
    for (int b = 0; b < count_; ++b) {
      const SampleBox& box = entries_[b].box[group];
      if (box.i0 > box.i1) continue;
      walkers_[b].init(entries_[b].t, g, box);
      k_begin = std::min(k_begin, box.k0);
      k_end = std::max(k_end, box.k1);
    }
    SpanJob job;
    job.src = &planes_[group];
    job.nplanes = group == 0 ? 1 : 2;
    for (int k = k_begin; k <= k_end; ++k) {
      for (int p = 0; p < job.nplanes; ++p) job.dst[p] = out_.row(group + p, k);
      int x_begin = g.width, x_end = 0, nx = 2, ny = 2;
      for (int b = 0; b < count_; ++b) {
        const BatchEntry& e = entries_[b];
        const SampleBox& box = e.box[group];
        if (box.i0 > box.i1 || k < box.k0 || k > box.k1) continue;
        int64_t lo, hi;
        bool special;
        walkers_[b].row(k, &lo, &hi, &special);
        const PlaneMap& m = e.map[group];
        int64_t hits = 0;
        for (int part = 0; part < 2; ++part) {
          // The regular span, then the special last column (odd chroma).
          int first, count;
          if (part == 0) {
            if (lo > hi) continue;
            first = static_cast<int>(lo);
            count = static_cast<int>(hi - lo + 1);
          } else {
            if (!special) continue;
            first = g.width - 1;
            count = 1;
          }
          hits += count;
          if (e.vector[group]) {
            stream_span(streams_[group], first, count, static_cast<int32_t>(m.left(first, k)),
                        static_cast<int32_t>(m.top(first, k)), static_cast<int32_t>(m.bx), static_cast<int32_t>(m.by),
                        m.fx, m.fy);
            x_begin = std::min(x_begin, first);
            x_end = std::max(x_end, first + count);
            nx = std::max(nx, m.fx.taps);
            ny = std::max(ny, m.fy.taps);
          } else {
            job.count = count;
            job.left0 = m.left(first, k);
            job.top0 = m.top(first, k);
            job.bx = m.bx;
            job.by = m.by;
            job.fx = &m.fx;
            job.fy = &m.fy;
            SpanJob at = job;
            for (int p = 0; p < job.nplanes; ++p) at.dst[p] = job.dst[p] + first;
            span_scalar(at);
            // A later triangle drawn directly wins over earlier streamed ones.
            if (streams_) std::fill_n(streams_[group].covered + first, count, 0);
          }
        }
        if (group == 0) covered_ += e.t.sign * hits;
      }
      if (x_begin < x_end) {
        const RowFilter filter = group == 0 ? pick_row_filter<1>(nx, ny) : pick_row_filter<2>(nx, ny);
        filter(streams_[group], x_begin, x_end, job.src, job.dst);
      }
    }
  }

  Image420& out_;
  const RowStream* streams_;
  PlaneGrid grids_[2];
  PlaneSource planes_[3];
  BatchEntry entries_[kBatch];
  SpanWalker walkers_[kBatch];
  int count_ = 0;
  int64_t covered_ = 0;
};

// Scratch of the row streams for an output `width` px wide: 7 int32
// arrays per plane group, each of plane width + 8 entries.
std::size_t stream_words(int width) {
  const std::size_t luma = static_cast<std::size_t>(width) + 8, chroma = static_cast<std::size_t>(width + 1) / 2 + 8;
  return 7 * (luma + chroma);
}

void make_streams(int32_t* words, int width, RowStream* streams) {
  const std::size_t n[2] = {static_cast<std::size_t>(width) + 8, static_cast<std::size_t>(width + 1) / 2 + 8};
  int32_t* w = words;
  for (int g = 0; g < 2; ++g) {
    RowStream& s = streams[g];
    s.left = w;
    s.top = w + n[g];
    s.width_x = w + 2 * n[g];
    s.recip_x = w + 3 * n[g];
    s.width_y = w + 4 * n[g];
    s.recip_y = w + 5 * n[g];
    s.covered = w + 6 * n[g];
    std::fill_n(s.covered, n[g], 0);
    w += 7 * n[g];
  }
}

// `scratch`: stream_words(out.width()) words for the vector path, or null
// for the portable path.
void render(const Image420& source, Size source_display, const WarpMesh& mesh, Image420& out, RenderStats* stats,
            int32_t* scratch) {
  const Size out_stored{out.width(), out.height()};
  const int64_t luma_pixels = int64_t{out_stored.width} * out_stored.height;
  if (stats) stats->uncovered_pixels = luma_pixels;
  if (out.empty() || source.empty() || source_display.width <= 0 || source_display.height <= 0 ||
      !mesh_is_valid(mesh))
    return;  // nothing drawn
  RowStream streams[2];
  if (scratch) make_streams(scratch, out.width(), streams);

  const Spaces sp = make_spaces(mesh, out_stored, Size{source.width(), source.height()}, source_display);
  Batcher batcher(source, out, scratch ? streams : nullptr);
  // The reference's order (for_each_triangle), a batch per mesh row.
  Triangle t;
  for (int r = 0; r < mesh.rows; ++r) {
    for (int c = 0; c < mesh.cols; ++c) {
      const int v00 = mesh.vertex_index(c, r), v10 = mesh.vertex_index(c + 1, r);
      const int v01 = mesh.vertex_index(c, r + 1), v11 = mesh.vertex_index(c + 1, r + 1);
      if (setup_triangle(mesh, sp, v00, v10, v11, &t)) batcher.add(t);
      if (setup_triangle(mesh, sp, v00, v11, v01, &t)) batcher.add(t);
    }
    batcher.flush();
  }
  if (stats) stats->uncovered_pixels = luma_pixels - std::clamp<int64_t>(batcher.covered(), 0, luma_pixels);
}

}  // namespace

void render_mesh(const Image420& source, Size source_display, const WarpMesh& mesh, Image420& out,
                 RenderStats* stats) {
  if (!cpu_has_avx2() || out.empty()) {
    render(source, source_display, mesh, out, stats, nullptr);
    return;
  }
  std::vector<int32_t> scratch(stream_words(out.width()));
  render(source, source_display, mesh, out, stats, scratch.data());
}

void render_mesh_portable(const Image420& source, Size source_display, const WarpMesh& mesh, Image420& out,
                          RenderStats* stats) {
  render(source, source_display, mesh, out, stats, nullptr);
}

Status Renderer::open(Size source_stored, Size output_stored) {
  constexpr int kMaxSide = 16384;
  for (Size s : {source_stored, output_stored})
    if (s.width <= 0 || s.height <= 0 || s.width > kMaxSide || s.height > kMaxSide)
      return invalid_argument("renderer: image size " + std::to_string(s.width) + "x" + std::to_string(s.height) +
                              " outside 1.." + std::to_string(kMaxSide));
  source_stored_ = source_stored;
  output_stored_ = output_stored;
  scratch_.assign(cpu_has_avx2() ? stream_words(output_stored.width) : 0, 0);
  open_ = true;
  return Status::ok();
}

Status Renderer::render(const Image420& source, Size source_display, const WarpMesh& mesh, Image420& out,
                        RenderStats* stats) {
  if (!open_) return internal_error("renderer used before open()");
  if (Size{source.width(), source.height()} != source_stored_ || Size{out.width(), out.height()} != output_stored_)
    return invalid_argument("renderer: images do not have the sizes given to open()");
  sr::render(source, source_display, mesh, out, stats, scratch_.empty() ? nullptr : scratch_.data());
  return Status::ok();
}

}  // namespace sr
