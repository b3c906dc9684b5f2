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
//   range check guarantees) and its filter parameters (x and y packed in
//   one int32 each) into row arrays, a later triangle overwriting an
//   earlier one exactly as its drawing would. Stage B then filters the
//   whole row in groups of 8 (AVX2) or 16 (AVX-512) samples, every lane
//   with its own parameters: no per-span start-up, no partial group per
//   span. A box of at most 4 x 4 taps (shrink <= 3) is filtered by the
//   vector code: when the 4 lanes of each 128-bit part start within 12
//   source bytes and one row of each other (a near-axis-aligned warp),
//   each box row is one 16-byte load per part spread to the lanes by
//   vpshufb, and lanes starting a row lower take their weights a row later;
//   otherwise a 32-bit gather per box row fetches each lane's 4 taps. The
//   weights are sample_box's integers (vpmulhrsw computes its rounding
//   exactly, see AxisFilter::recip). Boxes past the left or right edge read
//   their clamped taps from per-row aprons (AVX-512), or use sample_box
//   (AVX2); triangles beyond the vector limits use sample_box. The U and V
//   planes share coordinates and weights.
//
// * The AVX-512 kernels' row stream is smaller (IndexStream): a byte per
//   sample naming its triangle and a per-triangle table, from which stage
//   B computes each lane's box edges (exactly, modulo 2^32); their span
//   walkers are stepped 8 triangles to a register (Batcher::draw16).
//
// * Separable runs (AVX-512 kernels, axis-aligned batches): where a span's
//   box top edge is the same to 1/256 sample at both ends (by == 0: every
//   baseline method), all its samples share their box rows and y weights,
//   so stage A draws it directly, the vertical sums first on contiguous
//   bytes and the x taps from them by vpermw (draw_separable16), the two
//   triangles of a cell as one run: the same integers summed in another
//   order, so the same bits.
//
// * Whole rows (AVX-512 kernels, batches whose triangles all have by == 0
//   and one top edge function: the baseline methods and the floating
//   method's solutions): each output row's vertical sums once over the
//   source columns, then every group of 16 samples from them (top_row,
//   axis_row; the x weights per column once per batch when cx == 0 too).
//   The separable runs remain for batches where this does not hold.
//
// * Dispatch: AVX-512 (F, VL, BW, DQ) or AVX2 when the CPU has it
//   (function-level target attributes, so the rest of the project keeps
//   the baseline ISA), else the portable path (the same batches, spans
//   filtered by sample_box); all give the same bits by construction, and
//   the tests check each against the reference.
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
  inline __attribute__((always_inline)) void row(int k, int64_t* lo, int64_t* hi, bool* special) {
    if (k == box.k0 || (odd_rows && k == g->height - 1)) {
      const int64_t py = g->test_coordinate(k, g->luma_height);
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
    *special = special_col && special_at(k);
  }

  // Whether row k covers the special last column (special_col): tested
  // directly, as the reference does.
  bool special_at(int k) const {
    const int64_t py = g->test_coordinate(k, g->luma_height);
    bool in = true;
    for (int j = 0; j < 3; ++j) in = in && e.row_value(*t, j, py) - e.dy[j] * special_px >= 0;
    return in;
  }
};

struct PlaneSource {
  const uint8_t* base;
  int stride, width, height;
  // Per row, kApron bytes: the plane's first 16 columns preceded by 16
  // copies of column 0, then its last 16 columns followed by 16 copies of
  // the last: the 16-byte row loads of boxes that reach past the left or
  // right edge read their clamped taps from here (AVX-512 kernels; null
  // when not built or the plane is narrower than 16).
  const uint8_t* apron = nullptr;
};
constexpr int kApron = 64;

// The bytes of the aprons of all planes of a `source`-sized image.
std::size_t apron_bytes(Size source) {
  std::size_t n = 0;
  for (int p = 0; p < Image420::kPlanes; ++p) n += static_cast<std::size_t>(Image420::plane_height(source.height, p)) * kApron;
  return n;
}

void fill_apron(const uint8_t* plane, int stride, int width, int height, uint8_t* apron) {
  for (int y = 0; y < height; ++y, plane += stride, apron += kApron) {
    std::memset(apron, plane[0], 16);
    std::memcpy(apron + 16, plane, 16);
    std::memcpy(apron + 32, plane + width - 16, 16);
    std::memset(apron + 48, plane[width - 1], 16);
  }
}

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
// of the row, box edges and filter parameters. Arrays of plane width + 16
// entries. A vector triangle's filter has at most 4 taps per axis, so its
// widths (<= 770) and halved reciprocals (<= 32767) fit 16 bits: x and y
// share one int32 each. A width is never 0, so widths == 0 marks a sample
// no vector-drawn triangle covers (all 0 between rows).
struct RowStream {
  int32_t* left;
  int32_t* top;
  int32_t* widths;  // AxisFilter::width of x | of y << 16; 0: not covered
  int32_t* recips;  // AxisFilter::recip / 2 of x | of y << 16
};

inline int32_t pack16(int32_t lo, int32_t hi) { return static_cast<int32_t>(static_cast<uint32_t>(lo) | static_cast<uint32_t>(hi) << 16); }

// The AVX-512 kernels' row stream, smaller and cheaper to write: per
// sample of the row one byte, the index in the batch of the vector
// triangle that draws it (kNoTriangle: none), and per triangle of the
// batch one entry of a parameter table: its box edges at column 0 of the
// row, its slopes bx, by and its packed widths and halved reciprocals (as
// in RowStream). Stage B looks each lane's entry up (one vpermt2d per
// table: a batch holds at most 32 triangles) and computes its edges
// left(i, k) = left(0, k) + bx i in int32 modulo 2^32: the reference's
// int64 value fits int32 at every sample of the triangle's box
// (fits_int32), so the wrapped sum is that value exactly. Stage A writes
// one byte per sample and two int32 per triangle and row, instead of 16
// bytes per sample.
//
// A batch of the AVX-512 kernels spans kEvexRows mesh rows (up to
// kEvexPart triangles of each), so that the output rows where two mesh
// rows meet (under a warp the seam zigzags over a dozen rows) are
// filtered once, not once per mesh row with half-empty groups. The ids
// are labels, not the drawing order (stage A keeps that): triangle n of
// the batch's mesh row p is id n kEvexRows + p, so the triangles a group
// of 16 samples sees, also across a seam, have ids within 16 of each
// other, and stage B reads their entries with one load and a vpermd per
// table row (a gather otherwise).
constexpr int kEvexRows = 1, kEvexPart = 64;
constexpr int kEvexBatch = kEvexRows * kEvexPart;  // ids < kNoTriangle
// A table row holds kEvexBatch entries and 16 of padding, so that the 16
// entries from any triangle's on load as one vector.
constexpr int kTabStride = kEvexBatch + 16;
constexpr uint8_t kNoTriangle = 0xFF;
static_assert(kEvexBatch < kNoTriangle, "ids are bytes");
static_assert(kEvexBatch <= 64, "table_entry reads 64 entries");
enum : int { kTabLeft = 0, kTabTop, kTabBx, kTabBy, kTabWidths, kTabRecips, kTabCount };
struct IndexStream {
  uint8_t* ids;    // plane width + 16 bytes, kNoTriangle between rows
  int32_t* table;  // kTabCount rows of kTabStride entries
};

#define SR_AVX2 __attribute__((target("avx2")))
#define SR_AVX512 __attribute__((target("avx2,avx512f,avx512vl,avx512bw,avx512dq")))

// Stage A for one span of a vector-drawn triangle: samples lo..lo+n-1.
SR_AVX2 inline void stream_span(const RowStream& s, int lo, int n, int32_t left0, int32_t top0, int32_t bx, int32_t by,
                         const AxisFilter& fx, const AxisFilter& fy) {
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  __m256i left = _mm256_add_epi32(_mm256_set1_epi32(left0), _mm256_mullo_epi32(lane, _mm256_set1_epi32(bx)));
  __m256i top = _mm256_add_epi32(_mm256_set1_epi32(top0), _mm256_mullo_epi32(lane, _mm256_set1_epi32(by)));
  const __m256i step_x = _mm256_set1_epi32(bx * 8), step_y = _mm256_set1_epi32(by * 8);
  const __m256i widths = _mm256_set1_epi32(pack16(fx.width, fy.width));
  const __m256i recips = _mm256_set1_epi32(pack16(fx.recip / 2, fy.recip / 2));
  int x = 0;
  for (; x + 8 <= n; x += 8) {
    const int i = lo + x;
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(s.left + i), left);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(s.top + i), top);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(s.widths + i), widths);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(s.recips + i), recips);
    left = _mm256_add_epi32(left, step_x);
    top = _mm256_add_epi32(top, step_y);
  }
  if (x < n) {  // the rest, without touching samples past the span
    const int i = lo + x;
    const __m256i mask = _mm256_cmpgt_epi32(_mm256_set1_epi32(n - x), lane);
    _mm256_maskstore_epi32(s.left + i, mask, left);
    _mm256_maskstore_epi32(s.top + i, mask, top);
    _mm256_maskstore_epi32(s.widths + i, mask, widths);
    _mm256_maskstore_epi32(s.recips + i, mask, recips);
  }
}

// Stage A of the AVX-512 kernels for one span: n >= 1 bytes `id` from p on
// (EVEX byte-masked stores: vpmaskmovd stores are slow on AMD, these are not).
SR_AVX512 inline void fill_ids(uint8_t* p, int n, uint8_t id) {
  const __m512i v = _mm512_set1_epi8(static_cast<char>(id));
  for (; n > 64; n -= 64, p += 64) _mm512_storeu_si512(p, v);
  _mm512_mask_storeu_epi8(p, n == 64 ? ~uint64_t{0} : (uint64_t{1} << n) - 1, v);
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

// vpshufb controls (per 128 bits) copying each 32-bit lane's low (high)
// 16-bit half into both halves.
SR_AVX2 inline __m128i low_halves() { return _mm_setr_epi8(0, 1, 0, 1, 4, 5, 4, 5, 8, 9, 8, 9, 12, 13, 12, 13); }
SR_AVX2 inline __m128i high_halves() { return _mm_setr_epi8(2, 3, 2, 3, 6, 7, 6, 7, 10, 11, 10, 11, 14, 15, 14, 15); }

// Byte masks of the 8 lanes of a group, indexed by the lanes' coverage bits:
// byte k is 0xFF when lane k is covered.
struct ByteMasks {
  uint64_t m[256];
  constexpr ByteMasks() : m() {
    for (int c = 0; c < 256; ++c)
      for (int k = 0; k < 8; ++k)
        if ((c >> k) & 1) m[c] |= uint64_t{0xFF} << (8 * k);
  }
};
constexpr ByteMasks kByteMasks;

// The covered lanes (`cov`, a bit per lane; `widths`, their packed widths)
// of the group at `x` through sample_box: the group's taps reach beyond the left or right edge, which
// the reference formula clamps. Rare (edge columns), so kept out of line.
template <int NP, int kLanes>
__attribute__((noinline)) void group_scalar(const RowStream& s, int x, uint32_t cov, const int32_t* widths,
                                            const PlaneSource* src, uint8_t* const* dst) {
  for (int k = 0; k < kLanes; ++k) {
    if (((cov >> k) & 1) == 0) continue;
    const int i = x + k;
    const uint32_t w = static_cast<uint32_t>(widths[k]), r = static_cast<uint32_t>(s.recips[i]);
    const AxisFilter fx = filter_of_width(static_cast<int32_t>(w & 0xFFFF), static_cast<int32_t>(2 * (r & 0xFFFF)));
    const AxisFilter fy = filter_of_width(static_cast<int32_t>(w >> 16), static_cast<int32_t>(2 * (r >> 16)));
    for (int p = 0; p < NP; ++p)
      dst[p][i] = sample_box(src[p].base, src[p].stride, src[p].width, src[p].height, s.left[i], s.top[i], fx, fy);
  }
}

// The same for 16 lanes whose parameters are given per lane (AVX-512).
template <int NP>
__attribute__((noinline)) void group_scalar16(int x, uint32_t cov, const int32_t* left, const int32_t* top,
                                              const int32_t* widths, const int32_t* recips, const PlaneSource* src,
                                              uint8_t* const* dst) {
  for (int k = 0; k < 16; ++k) {
    if (((cov >> k) & 1) == 0) continue;
    const uint32_t w = static_cast<uint32_t>(widths[k]), r = static_cast<uint32_t>(recips[k]);
    const AxisFilter fx = filter_of_width(static_cast<int32_t>(w & 0xFFFF), static_cast<int32_t>(2 * (r & 0xFFFF)));
    const AxisFilter fy = filter_of_width(static_cast<int32_t>(w >> 16), static_cast<int32_t>(2 * (r >> 16)));
    for (int p = 0; p < NP; ++p)
      dst[p][x + k] = sample_box(src[p].base, src[p].stride, src[p].width, src[p].height, left[k], top[k], fx, fy);
  }
}

// Stage B: filters the covered samples of x_begin..x_end-1 of the row
// stream into dst (NP planes). NX, NY: the most taps of any triangle in
// the row (2..4); lanes with fewer get zero weights for the rest, as in
// sample_box. Groups of 8 start at multiples of 8, so a group's 8-byte
// store stays inside the row's stride (rows are 64-byte aligned,
// platform/image.h) and its 8 stream entries inside the arrays (plane width
// + 16 entries); lanes outside x_begin..x_end are uncovered and keep their
// bytes.
template <int NX, int NY, int NP>
SR_AVX2 void filter_row(const RowStream& s, int x_begin, int x_end, const PlaneSource* src, uint8_t* const* dst) {
  const __m256i zero = _mm256_setzero_si256();
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256i round = _mm256_set1_epi32(1 << 15);
  const __m256i byte_ramp = _mm256_set1_epi32(0x03020100), byte_splat = _mm256_set1_epi32(0x01010101);
  const __m256i max_rel = _mm256_set1_epi32(12), one = _mm256_set1_epi32(1);
  const __m256i last_row_v = _mm256_set1_epi32(src[0].height - 1);
  const __m256i stride_v = _mm256_set1_epi32(src[0].stride);
  // A 16-byte row load from `base` stays in the row.
  // (A base read as unsigned: negative ones fail too; int64 so that a
  // negative bound fails every base.)
  const int64_t last_base = int64_t{src[0].width} - 16;
  const int last_row = src[0].height - 1;
  const std::ptrdiff_t stride = src[0].stride;
  // Box rows j .. j + NY (NY + 1 rows at most: lanes a row lower) need no
  // clamping for j in 0..last_interior.
  const int64_t last_interior = int64_t{last_row} - NY;
  // Local copies: the compiler cannot tell that the stores below leave the
  // stream's pointers alone.
  const int32_t* const s_left = s.left;
  const int32_t* const s_top = s.top;
  int32_t* const s_widths = s.widths;
  const int32_t* const s_recips = s.recips;
  const uint8_t* base[NP];
  uint8_t* out[NP];
  for (int p = 0; p < NP; ++p) {
    base[p] = src[p].base;
    out[p] = dst[p];
  }

  for (int x = x_begin & ~7; x < x_end; x += 8) {
    __m256i widths = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(s_widths + x));
    if (_mm256_testz_si256(widths, widths)) continue;
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(s_widths + x), zero);  // ready for the next row
    const __m256i inactive = _mm256_cmpeq_epi32(widths, zero);
    const uint32_t cov = ~static_cast<uint32_t>(_mm256_movemask_ps(_mm256_castsi256_ps(inactive))) & 0xFF;  // bit per lane
    __m256i left = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(s_left + x));
    __m256i top = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(s_top + x));
    __m256i recips = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(s_recips + x));
    if (cov != 0xFF) {
      // Lanes no vector triangle covers hold stale values: give them the
      // first covered lane's, so they neither fault nor spoil the checks.
      const int first = __builtin_ctz(cov);
      const __m256i idx = _mm256_blendv_epi8(lane, _mm256_set1_epi32(first), inactive);
      left = _mm256_permutevar8x32_epi32(left, idx);
      top = _mm256_permutevar8x32_epi32(top, idx);
      widths = _mm256_permutevar8x32_epi32(widths, idx);
      recips = _mm256_permutevar8x32_epi32(recips, idx);
    }
    const __m256i wx = _mm256_and_si256(widths, _mm256_set1_epi32(0xFFFF)), wy = _mm256_srli_epi32(widths, 16);
    // Each halved reciprocal in both 16-bit halves of its lane (vpmulhrsw).
    const __m256i rx = _mm256_shuffle_epi8(recips, _mm256_broadcastsi128_si256(low_halves()));
    const __m256i ry = _mm256_shuffle_epi8(recips, _mm256_broadcastsi128_si256(high_halves()));
    const __m256i i0 = _mm256_srai_epi32(left, kCoordBits), j0 = _mm256_srai_epi32(top, kCoordBits);
    const __m256i imin = half_min(i0), jmin = half_min(j0);
    const __m256i rel = _mm256_sub_epi32(i0, imin), jd = _mm256_sub_epi32(j0, jmin);
    const int base_lo = _mm256_cvtsi256_si32(imin), base_hi = _mm256_extract_epi32(imin, 4);
    const int j_lo = _mm256_cvtsi256_si32(jmin), j_hi = _mm256_extract_epi32(jmin, 4);
    const __m256i far = _mm256_or_si256(_mm256_cmpgt_epi32(rel, max_rel), _mm256_cmpgt_epi32(jd, one));
    const bool rows_ok = _mm256_testz_si256(far, far) && int64_t{static_cast<uint32_t>(base_lo)} <= last_base &&
                         int64_t{static_cast<uint32_t>(base_hi)} <= last_base;
    if (!rows_ok) {
      const __m256i outside =
          _mm256_or_si256(_mm256_cmpgt_epi32(zero, i0), _mm256_cmpgt_epi32(i0, _mm256_set1_epi32(src[0].width - 4)));
      if (!_mm256_testz_si256(outside, outside)) {
        // Taps beyond the left or right edge: the reference formula clamps them.
        // (The stream's widths are already cleared: pass the group's.)
        alignas(32) int32_t w[8];
        _mm256_store_si256(reinterpret_cast<__m256i*>(w), widths);
        group_scalar<NP, 8>(s, x, cov, w, src, out);
        continue;
      }
    }
    __m256i wlo, whi, wyk[NY];
    x_weights<NX>(left, wx, rx, &wlo, &whi);
    y_weights<NY>(top, wy, ry, wyk);
    __m256i result[NP];
    if (rows_ok) {
      // Each half loads 16 bytes of a box row from its leftmost first tap;
      // lane byte k takes byte (its first tap - base) + k. Lanes whose box
      // starts a row below their half's first row take their weights a row
      // later; trailing rows whose weight is 0 in every lane add nothing
      // and are skipped.
      const __m256i control = _mm256_add_epi32(_mm256_mullo_epi32(rel, byte_splat), byte_ramp);
      // Branch-free, as in filter_row16: the first NY rows always, the
      // extra row only when some lane weights it.
      const __m256i lower = _mm256_cmpeq_epi32(jd, one);
      __m256i wrow[NY + 1];
      for (int r = 0; r <= NY; ++r) {
        const __m256i own = r < NY ? wyk[r] : zero, shifted = r > 0 ? wyk[r - 1] : zero;
        wrow[r] = _mm256_blendv_epi8(own, shifted, lower);
      }
      const int rows = _mm256_testz_si256(wrow[NY], wrow[NY]) ? NY : NY + 1;
      const bool interior = int64_t{static_cast<uint32_t>(j_lo)} <= last_interior &&
                            int64_t{static_cast<uint32_t>(j_hi)} <= last_interior;
      for (int p = 0; p < NP; ++p) {
        const uint8_t* lo = base[p] + j_lo * stride + base_lo;
        const uint8_t* hi = base[p] + j_hi * stride + base_hi;
        __m256i acc = round;
#pragma GCC unroll 8
        for (int r = 0; r <= NY; ++r) {
          if (r >= rows) break;
          const uint8_t* row_lo = lo + r * stride;
          const uint8_t* row_hi = hi + r * stride;
          if (!interior) {  // near the top or bottom: the rows clamp
            row_lo = base[p] + std::clamp(j_lo + r, 0, last_row) * stride + base_lo;
            row_hi = base[p] + std::clamp(j_hi + r, 0, last_row) * stride + base_hi;
          }
          const __m256i raw = _mm256_loadu2_m128i(reinterpret_cast<const __m128i*>(row_hi),
                                                  reinterpret_cast<const __m128i*>(row_lo));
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
        const int* b = reinterpret_cast<const int*>(base[p]);
        __m256i acc = round;
        for (int r = 0; r < NY; ++r) {
          const __m256i g = _mm256_i32gather_epi32(b, index[r], 1);
          acc = _mm256_add_epi32(acc, _mm256_mullo_epi32(horizontal(g, wlo, whi), wyk[r]));
        }
        result[p] = acc;
      }
    }
    // Only covered samples change.
    if (cov == 0xFF) {
      for (int p = 0; p < NP; ++p) _mm_storel_epi64(reinterpret_cast<__m128i*>(out[p] + x), pack_lanes(result[p]));
    } else {
      const __m128i keep = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(&kByteMasks.m[cov]));
      for (int p = 0; p < NP; ++p) {
        uint8_t* d = out[p] + x;
        const __m128i old = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(d));
        _mm_storel_epi64(reinterpret_cast<__m128i*>(d), _mm_blendv_epi8(old, pack_lanes(result[p]), keep));
      }
    }
  }
}

// ---- The AVX-512 build of stage B: the same formula on 16 lanes. ----
//
// Each 128-bit quarter of a register does what a half does in the AVX2
// kernel (4 lanes, one 16-byte load per box row spread by vpshufb); the
// horizontal pair sums are deferred to the end of the box (each lane's two
// 32-bit partial sums are weighted by its y weight separately), as 512-bit
// code has no vphaddd. Integer sums in another order: the same integers.
//
// GCC 12's AVX-512 intrinsics start many results from
// _mm512_undefined_epi32(), which -Wmaybe-uninitialized reports once
// inlined (a known false positive of the headers, not of this code).
#if defined(__GNUC__) && !defined(__clang__)  // clang has no -Wmaybe-uninitialized (and would warn of that)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

template <int NX>
SR_AVX512 inline void x_weights16(__m512i left, __m512i width, __m512i recip_half, __m512i* wlo, __m512i* whi) {
  const __m512i zero = _mm512_setzero_si512();
  const __m512i t = _mm512_and_si512(_mm512_srli_epi32(left, kCoordBits - kWeightBits), _mm512_set1_epi32(kWeightOne - 1));
  const __m512i end = _mm512_add_epi32(t, width);  // <= 1023
  __m512i p12 = _mm512_or_si512(end, _mm512_slli_epi32(end, 16));
  p12 = _mm512_sub_epi16(p12, _mm512_set1_epi32(kWeightOne | (2 * kWeightOne) << 16));
  p12 = _mm512_min_epi16(_mm512_max_epi16(p12, zero), _mm512_set1_epi16(kWeightOne));
  p12 = _mm512_mulhrs_epi16(p12, recip_half);
  __m512i sum = _mm512_madd_epi16(p12, _mm512_set1_epi16(1));  // w1 + w2
  __m512i w23 = _mm512_srli_epi32(p12, 16);
  if (NX == 4) {
    __m512i o3 = _mm512_sub_epi32(end, _mm512_set1_epi32(3 * kWeightOne));
    o3 = _mm512_min_epi32(_mm512_max_epi32(o3, zero), _mm512_set1_epi32(kWeightOne));
    o3 = _mm512_mulhrs_epi16(o3, recip_half);  // the high half is 0
    sum = _mm512_add_epi32(sum, o3);
    w23 = _mm512_or_si512(w23, _mm512_slli_epi32(o3, 16));
  }
  const __m512i w0 = _mm512_sub_epi32(_mm512_set1_epi32(kWeightOne), sum);
  const __m512i w01 = _mm512_mask_blend_epi16(0xAAAAAAAAu, w0, _mm512_slli_epi32(p12, 16));
  *wlo = _mm512_unpacklo_epi32(w01, w23);
  *whi = _mm512_unpackhi_epi32(w01, w23);
}

template <int NY>
SR_AVX512 inline void y_weights16(__m512i top, __m512i width, __m512i recip_half, __m512i* w) {
  const __m512i zero = _mm512_setzero_si512();
  const __m512i t = _mm512_and_si512(_mm512_srli_epi32(top, kCoordBits - kWeightBits), _mm512_set1_epi32(kWeightOne - 1));
  const __m512i end = _mm512_add_epi32(t, width);
  __m512i sum = zero;
  for (int k = 1; k < NY; ++k) {
    __m512i o = _mm512_sub_epi32(end, _mm512_set1_epi32(k * kWeightOne));
    if (NY > 2) o = _mm512_min_epi32(_mm512_max_epi32(o, zero), _mm512_set1_epi32(kWeightOne));
    o = _mm512_mulhrs_epi16(o, recip_half);  // the high half is 0
    w[k] = o;
    sum = _mm512_add_epi32(sum, o);
  }
  w[0] = _mm512_sub_epi32(_mm512_set1_epi32(kWeightOne), sum);
}

// Minimum over each quarter (4 lanes), broadcast within the quarter.
SR_AVX512 inline __m512i quarter_min(__m512i v) {
  v = _mm512_min_epi32(v, _mm512_shuffle_epi32(v, _MM_PERM_CDAB));
  return _mm512_min_epi32(v, _mm512_shuffle_epi32(v, _MM_PERM_BADC));
}

// One box row: the bytes of 16 lanes (4 taps each) times the x weights,
// times the row's y weight, added to the deferred sums.
SR_AVX512 inline void accumulate16(__m512i bytes, __m512i wlo, __m512i whi, __m512i wy, __m512i* acc_lo,
                                   __m512i* acc_hi) {
  const __m512i zero = _mm512_setzero_si512();
  const __m512i lo = _mm512_madd_epi16(_mm512_unpacklo_epi8(bytes, zero), wlo);  // lanes 0, 1 of each quarter
  const __m512i hi = _mm512_madd_epi16(_mm512_unpackhi_epi8(bytes, zero), whi);  // lanes 2, 3
  *acc_lo = _mm512_add_epi32(*acc_lo, _mm512_mullo_epi32(lo, _mm512_unpacklo_epi32(wy, wy)));
  *acc_hi = _mm512_add_epi32(*acc_hi, _mm512_mullo_epi32(hi, _mm512_unpackhi_epi32(wy, wy)));
}

// 16 int32 lanes >= 0 to bytes, saturating at 255, in a register. The
// empty asm keeps the compiler from fusing the narrowing into the
// following store: in draw_separable16 the fused vpmovusdb-to-memory was
// the hottest instruction of the profile (perf, cpu-clock), the register
// form and a separate store are not. (filter_row16 keeps finish16's plain
// form: there the barrier measured no better.)
SR_AVX512 inline __m128i narrow16(__m512i v) {
  __m128i b = _mm512_cvtusepi32_epi8(v);
  __asm__("" : "+v"(b));
  return b;
}

// The deferred pair sums, rounded and clamped to 16 bytes in lane order.
SR_AVX512 inline __m128i finish16(__m512i acc_lo, __m512i acc_hi) {
  const __m512 a = _mm512_castsi512_ps(acc_lo), b = _mm512_castsi512_ps(acc_hi);
  const __m512i even = _mm512_castps_si512(_mm512_shuffle_ps(a, b, _MM_SHUFFLE(2, 0, 2, 0)));
  const __m512i odd = _mm512_castps_si512(_mm512_shuffle_ps(a, b, _MM_SHUFFLE(3, 1, 3, 1)));
  __m512i v = _mm512_add_epi32(_mm512_add_epi32(even, odd), _mm512_set1_epi32(1 << 15));
  v = _mm512_max_epi32(_mm512_srai_epi32(v, 16), _mm512_setzero_si512());
  return _mm512_cvtusepi32_epi8(v);  // saturates at 255
}

// ---- Separable spans (AVX-512): a row's box rows shared by a whole span. ----
//
// The y taps of a sample depend only on its box's top edge to 1/256
// sample (top >> 8: the first row and the 8 fraction bits axis_taps
// uses). Along a span top = top(lo) + by (i - lo) is monotone, so when
// top >> 8 is the same at both ends of the span (by == 0: every
// axis-aligned map, the baseline methods), every sample of the span has
// the same y taps and weights, and the box sum factors:
//   sum_l wy_l sum_k wx_k s[l][c_i + k] = sum_k wx_k v[c_i + k],
//   v[c] = sum_l wy_l s[l][c],
// the same integers in another order, so the same bits. v is computed
// once per source column (contiguous bytes, 32 columns a vector), then
// each lane takes its NX taps of v by vpermw. With every y weight >= 0
// (checked; axis_taps' weight 0 can be -1 or -2) and summing to 256,
// 0 <= v <= 255 * 256 < 2^16: exact in 16-bit lanes. vpmaddwd is signed,
// so the horizontal step uses v - 2^15 (in -2^15 .. 2^15 - 256) and adds
// 2^15 * 256 back: the x weights sum to exactly 256.

// The x weights of 16 lanes as pairs (w0 | w1 << 16, w2 | w3 << 16), as
// x_weights16 computes them (taps beyond the filter's get 0).
SR_AVX512 inline void x_pairs16(__m512i left, __m512i width, __m512i recip_half, __m512i* w01, __m512i* w23) {
  const __m512i zero = _mm512_setzero_si512();
  const __m512i t = _mm512_and_si512(_mm512_srli_epi32(left, kCoordBits - kWeightBits), _mm512_set1_epi32(kWeightOne - 1));
  const __m512i end = _mm512_add_epi32(t, width);  // <= 1023
  __m512i p12 = _mm512_or_si512(end, _mm512_slli_epi32(end, 16));
  p12 = _mm512_sub_epi16(p12, _mm512_set1_epi32(kWeightOne | (2 * kWeightOne) << 16));
  p12 = _mm512_min_epi16(_mm512_max_epi16(p12, zero), _mm512_set1_epi16(kWeightOne));
  p12 = _mm512_mulhrs_epi16(p12, recip_half);
  __m512i o3 = _mm512_sub_epi32(end, _mm512_set1_epi32(3 * kWeightOne));
  o3 = _mm512_min_epi32(_mm512_max_epi32(o3, zero), _mm512_set1_epi32(kWeightOne));
  o3 = _mm512_mulhrs_epi16(o3, recip_half);  // the high half is 0
  const __m512i sum = _mm512_add_epi32(_mm512_madd_epi16(p12, _mm512_set1_epi16(1)), o3);  // w1 + w2 + w3
  const __m512i w0 = _mm512_sub_epi32(_mm512_set1_epi32(kWeightOne), sum);
  *w01 = _mm512_mask_blend_epi16(0xAAAAAAAAu, w0, _mm512_slli_epi32(p12, 16));
  *w23 = _mm512_or_si512(_mm512_srli_epi32(p12, 16), _mm512_slli_epi32(o3, 16));
}

// Whether a vector triangle's spans may be separable at all (the exact
// test is per span, separable_ok): columns advance by at most 1.8
// per sample (16 lanes' taps within a 32-column window), left to right,
// and top >> 8 can stay constant over the triangle's width.
inline bool separable_candidate(const PlaneMap& m, const SampleBox& box, int plane_width) {
  return plane_width >= 32 && m.bx >= 0 && 15 * m.bx < (int64_t{27} << kCoordBits) &&
         std::abs(m.by) * (int64_t{box.i1} - box.i0) < (int64_t{1} << (kCoordBits - kWeightBits));
}

// A run of samples lo..lo+n-1 (n >= 1) of one output row with box edges
// left0 + bx s and top0 + by s (s = 0..n-1) and filters fx, fy: one
// triangle's span, or the spans of consecutive triangles that continue
// one another exactly (the two triangles of an axis-aligned cell share
// their map: same box, same anchor).
struct SepSpan {
  int lo, n;
  int64_t left0, bx, top0, by;
  const AxisFilter* fx;
  const AxisFilter* fy;
};

inline bool same_filter(const AxisFilter& a, const AxisFilter& b) { return a.width == b.width && a.recip == b.recip; }

// Whether `b` continues `a` (it starts where `a` ends, on the same affine
// edges and filters), so that the two are one SepSpan.
inline bool continues(const SepSpan& a, const SepSpan& b) {
  return b.lo == a.lo + a.n && b.bx == a.bx && b.by == a.by && same_filter(*b.fx, *a.fx) &&
         same_filter(*b.fy, *a.fy) && b.left0 == a.left0 + a.bx * a.n && b.top0 == a.top0 + a.by * a.n;
}

// `run` extended by the span `next` drawn after it, when one continues the
// other (either side: a row meets a cell's upper-right triangle, drawn
// first, right of its lower-left one; the two are disjoint, so their order
// does not matter).
inline bool join(const SepSpan& run, const SepSpan& next, SepSpan* out) {
  if (continues(run, next)) {
    *out = run;
  } else if (continues(next, run)) {
    *out = next;
  } else {
    return false;
  }
  out->n = run.n + next.n;
  return true;
}

// Whether the run is separable (top >> 8 the same at both ends, so at
// every sample), its y weights are all >= 0, and all its x taps lie inside
// the plane (no clamping in x; rows clamp as in sample_box). `src`: the
// plane (of width >= 32, separable_candidate).
inline bool separable_ok(const SepSpan& r, const PlaneSource& src) {
  const int64_t top1 = r.top0 + r.by * (r.n - 1);
  if ((r.top0 >> (kCoordBits - kWeightBits)) != (top1 >> (kCoordBits - kWeightBits))) return false;
  const int64_t left1 = r.left0 + r.bx * (r.n - 1);
  if ((r.left0 >> kCoordBits) < 0 || (left1 >> kCoordBits) + r.fx->taps - 1 > src.width - 1) return false;
  AxisTaps ty;
  axis_taps(r.top0, *r.fy, &ty);
  for (int l = 0; l < r.fy->taps; ++l)
    if (ty.weight[l] < 0) return false;
  return true;
}

// Draws a run that separable_ok accepted into the output row(s) dst of NP
// planes sharing the map.
template <int NP>
SR_AVX512 inline __attribute__((always_inline)) void draw_separable16(const PlaneSource* src, uint8_t* const* dst, const SepSpan& run) {
  const int lo = run.lo, n = run.n;
  const int64_t left0 = run.left0, bx = run.bx;
  const AxisFilter& fx = *run.fx;
  const int w = src[0].width;
  AxisTaps ty;
  axis_taps(run.top0, *run.fy, &ty);
  const int last_row = src[0].height - 1;
  const std::ptrdiff_t stride = src[0].stride;
  // The box rows (clamped, as sample_box does) with a nonzero weight.
  std::ptrdiff_t row_off[kMaxTaps];
  __m512i wy[kMaxTaps];
  int rows = 0;
  for (int l = 0; l < run.fy->taps; ++l) {
    if (ty.weight[l] == 0) continue;
    row_off[rows] = static_cast<std::ptrdiff_t>(std::clamp<int64_t>(ty.first + l, 0, last_row)) * stride;
    wy[rows] = _mm512_set1_epi16(static_cast<int16_t>(ty.weight[l]));
    ++rows;
  }
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  const __m512i width_v = _mm512_set1_epi32(fx.width);
  const __m512i recip_v = _mm512_set1_epi16(static_cast<int16_t>(fx.recip / 2));
  const __m512i bias = _mm512_set1_epi32((1 << 23) + (1 << 15));  // 2^15 * 256 back, and the rounding
  const __m512i flip = _mm512_set1_epi16(static_cast<int16_t>(0x8000));
  // In int32 modulo 2^32: the values fit int32 (fits_int32), so this is exact.
  const __m512i left_lane = _mm512_add_epi32(_mm512_set1_epi32(static_cast<int32_t>(left0)),
                                             _mm512_mullo_epi32(lane, _mm512_set1_epi32(static_cast<int32_t>(bx))));
  const uint32_t bx32 = static_cast<uint32_t>(bx);
  for (int s = 0; s < n; s += 16) {
    // A run of 16 or more ends with a group of 16 overlapping the one
    // before (the same values written twice), so only runs shorter than 16
    // need a masked store.
    if (s + 16 > n && n >= 16) s = n - 16;
    const int32_t step = static_cast<int32_t>(bx32 * static_cast<uint32_t>(s));  // mod 2^32, exact as above
    const __m512i left = _mm512_add_epi32(left_lane, _mm512_set1_epi32(step));
    const __m512i first = _mm512_srai_epi32(left, kCoordBits);
    // The window of 32 columns from `ws`: lane 0's first tap, or the last
    // 32 columns of the plane (every lane's taps are inside the plane).
    const int ws = std::min(_mm_cvtsi128_si32(_mm512_castsi512_si128(first)), w - 32);
    const __m512i rel = _mm512_sub_epi32(first, _mm512_set1_epi32(ws));
    // Word 2j of lane j: rel, word 2j + 1: rel + 1 (taps 0, 1); then + 2.
    const __m512i idx01 = _mm512_add_epi32(_mm512_mullo_epi32(rel, _mm512_set1_epi32(0x10001)), _mm512_set1_epi32(0x10000));
    const __m512i idx23 = _mm512_add_epi32(idx01, _mm512_set1_epi32(0x20002));
    __m512i w01, w23;
    x_pairs16(left, width_v, recip_v, &w01, &w23);
    for (int p = 0; p < NP; ++p) {
      const uint8_t* b = src[p].base + ws;
      __m512i v = _mm512_setzero_si512();
      for (int r = 0; r < rows; ++r) {
        const __m512i bytes = _mm512_cvtepu8_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(b + row_off[r])));
        v = _mm512_add_epi16(v, _mm512_mullo_epi16(bytes, wy[r]));
      }
      v = _mm512_xor_si512(v, flip);  // v - 2^15 as int16
      __m512i acc = _mm512_add_epi32(_mm512_madd_epi16(_mm512_permutexvar_epi16(idx01, v), w01), bias);
      acc = _mm512_add_epi32(acc, _mm512_madd_epi16(_mm512_permutexvar_epi16(idx23, v), w23));
      const __m512i value = _mm512_max_epi32(_mm512_srai_epi32(acc, 16), _mm512_setzero_si512());
      if (n >= 16) _mm_storeu_si128(reinterpret_cast<__m128i*>(dst[p] + lo + s), narrow16(value));
      else _mm_mask_storeu_epi8(dst[p] + lo, static_cast<__mmask16>((1u << n) - 1), narrow16(value));
    }
  }
}

// ---- Batches of horizontal rows (AVX-512): a whole output row at once. ----
//
// In a batch whose triangles all have by == 0, a box's top edge depends
// only on the row: top(k) = ay + cy (k - ka) - half. When moreover every
// triangle of the batch has the same top edge function (ay - cy ka - half
// and cy equal, the same y filter), every covered sample of an output row
// has the same box rows and y weights, whichever triangle covers it, and
// the box sum factors as in draw_separable16: value = sum_k wx_k v[c + k],
// v[c] = sum_l wy_l s[l][c]. So per output row v is computed once over
// the source columns the batch reads (contiguous, 32 columns a vector;
// vertical_sums), and each group of 16 samples is then one 64-byte load
// of v, two vpermw and two vpmaddwd. The same integers in another order:
// the same bits. Taps outside the plane in x read v at the clamped column
// (v[clamp(c)] = sum_l wy_l s[l][clamp(c)], which is sample_box's clamp):
// v is padded with kAxisPad copies of its edge values on each side. Such
// batches: every mesh row of the baseline methods (linear, crop,
// letterbox, nonlinear, widezoom) and of the floating method's solutions,
// whose grid rows stay horizontal (every vertex of a row at one y).
//
// top_row (kTopRows): the x taps and weights per sample from the index
// stream's table, as filter_row16 gets them. axis_row (kAxisRows): when
// also cx == 0 everywhere (the baselines), a box's left edge depends only
// on the column, left(i) = ax + bx (i - ia) - half, so the x taps, weights
// and vpermw indices of every column are computed once per batch
// (AxisCache) and read per row.
//
// In axis_row, which triangle covers a sample no longer matters for its
// value, except where two triangles of different x maps both can reach a
// column (a sample centre exactly on a cell's vertical edge, whose owner
// the top-left rule decides; or any non-rectangular layout): such columns
// are marked, and a sample there whose owner (its id, still written by
// stage A) is not the triangle whose map the cache holds is recomputed
// with its owner's map from v (from_v). A column "can be reached" by a
// triangle when its test coordinate lies within the triangle's snapped x
// extent, a superset of the samples it covers.
constexpr int kAxisPad = 32;  // v's padding, columns each side

struct AxisCache {
  // Per output column (groups of 16; n16 groups): the x weights in pairs
  // (x_pairs16's w01, w23), vpermw indices of taps 0, 1 relative to the
  // group's window start ws (one per group), and the id of the triangle
  // whose map they are, or kNoTriangle where no other map can reach the
  // column (`check`). Built per batch: col_left, col_fx, col_owner.
  int32_t* w01;
  int32_t* w23;
  int32_t* idx01;
  int32_t* ws;
  int32_t* col_left;
  int32_t* col_fx;  // width | recip / 2 << 16
  uint8_t* col_owner;
  uint8_t* check;
  int16_t* v[2];  // v ^ 0x8000 per source column c at v[p][kAxisPad + c], c in -kAxisPad .. width + kAxisPad - 1
  // The batch's common top edge, top(k) = top_c + cy k, and y filter, and
  // the source columns any reachable tap reads (clamped to the plane).
  int64_t top_c, cy;
  AxisFilter fy;
  int c0, c1;
};

// Words of an AxisCache for an output plane of `out_width` samples and a
// source plane of `src_width`.
std::size_t axis_groups(int out_width) { return static_cast<std::size_t>(out_width + 15) / 16 + 1; }
std::size_t axis_words(int out_width, int src_width) {
  const std::size_t n = axis_groups(out_width) * 16;
  const std::size_t v = (static_cast<std::size_t>(src_width) + 4 * kAxisPad + 1) / 2;  // int16 pairs
  return 5 * n + axis_groups(out_width) + 2 * n / 4 + 2 * v;
}

void make_axis_cache(int32_t* w, int out_width, int src_width, AxisCache* a) {
  const std::size_t n = axis_groups(out_width) * 16;
  const std::size_t v = (static_cast<std::size_t>(src_width) + 4 * kAxisPad + 1) / 2;
  a->w01 = w;
  a->w23 = w + n;
  a->idx01 = w + 2 * n;
  a->col_left = w + 3 * n;
  a->col_fx = w + 4 * n;
  a->ws = w + 5 * n;
  int32_t* bytes = a->ws + axis_groups(out_width);
  a->col_owner = reinterpret_cast<uint8_t*>(bytes);
  a->check = reinterpret_cast<uint8_t*>(bytes + n / 4);
  a->v[0] = reinterpret_cast<int16_t*>(bytes + 2 * n / 4);
  a->v[1] = reinterpret_cast<int16_t*>(bytes + 2 * n / 4 + v);
}

// Entry `t0 + slot` (slot 0..15) of row t of an IndexStream table, from
// `t0` on: one load and a vpermd.
SR_AVX512 inline __m512i near_entry(const int32_t* t0, int t, __m512i slot) {
  return _mm512_permutexvar_epi32(slot, _mm512_loadu_si512(t0 + t * kTabStride));
}

// Entry `id` (0..63) of row t of an IndexStream table, any ids: two
// vpermt2d of 32 entries and a blend on bit 5 (`upper`).
SR_AVX512 inline __m512i table_entry(const int32_t* table, int t, __m512i id, __mmask16 upper) {
  const int32_t* row = table + t * kTabStride;
  const __m512i lo = _mm512_permutex2var_epi32(_mm512_loadu_si512(row), id, _mm512_loadu_si512(row + 16));
  const __m512i hi = _mm512_permutex2var_epi32(_mm512_loadu_si512(row + 32), id, _mm512_loadu_si512(row + 48));
  return _mm512_mask_blend_epi32(upper, lo, hi);
}

template <int NX, int NY, int NP>
SR_AVX512 void filter_row16(const IndexStream& s, int x_begin, int x_end, const PlaneSource* src, uint8_t* const* dst) {
  const __m512i zero = _mm512_setzero_si512();
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  const __m512i byte_ramp = _mm512_set1_epi32(0x03020100), byte_splat = _mm512_set1_epi32(0x01010101);
  const __m512i max_rel = _mm512_set1_epi32(12), one = _mm512_set1_epi32(1);
  const int last_row = src[0].height - 1;
  const __m512i last_row_v = _mm512_set1_epi32(last_row);
  const __m512i stride_v = _mm512_set1_epi32(src[0].stride);
  const std::ptrdiff_t stride = src[0].stride;
  // Valid 16-byte row loads start at 0..width-16; box rows j..j+NY need no
  // clamping for j in 0..last_row-NY. Negative bounds: nothing is valid.
  const bool loads_fit = src[0].width >= 16, rows_fit = last_row - NY >= 0;
  const bool aprons = src[0].apron != nullptr;
  const __m512i last_base_v = _mm512_set1_epi32(src[0].width - 16);
  const __m512i last_interior_v = _mm512_set1_epi32(last_row - NY);
  const __m512i last_i0_v = _mm512_set1_epi32(src[0].width - 4);
  uint8_t* const s_ids = s.ids;
  const int32_t* const table = s.table;
  const __m128i none = _mm_set1_epi8(static_cast<char>(kNoTriangle));
  const __m512i fifteen = _mm512_set1_epi32(15);
  const uint8_t* base[NP];
  uint8_t* out[NP];
  for (int p = 0; p < NP; ++p) {
    base[p] = src[p].base;
    out[p] = dst[p];
  }

  for (int x = x_begin & ~15; x < x_end; x += 16) {
    const __m128i id8 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(s_ids + x));
    const __mmask16 cov = _mm_cmpneq_epi8_mask(id8, none);
    if (cov == 0) continue;
    _mm_storeu_si128(reinterpret_cast<__m128i*>(s_ids + x), none);  // ready for the next row
    __m512i id = _mm512_cvtepu8_epi32(id8);
    __m512i column = _mm512_add_epi32(_mm512_set1_epi32(x), lane);
    if (cov != 0xFFFF) {
      // Uncovered lanes take the first covered lane's triangle and column
      // (hence its values), so they neither fault nor spoil the checks.
      const int first = __builtin_ctz(cov);
      id = _mm512_mask_blend_epi32(cov, _mm512_permutexvar_epi32(_mm512_set1_epi32(first), id), id);
      column = _mm512_mask_blend_epi32(cov, _mm512_set1_epi32(x + first), column);
    }
    // Each lane's entry of the table. Usually the group's triangles are
    // within 16 of lane 0's, from one below it (triangles are drawn left to
    // right, a cell's upper one first, and the lower one starts to its
    // left): one load of the 16 entries from there and a vpermd per table
    // row.
    __m512i left, top, widths, recips;
    const int id0 = std::max(_mm_cvtsi128_si32(_mm512_castsi512_si128(id)) - 1, 0);
    const __m512i slot = _mm512_sub_epi32(id, _mm512_set1_epi32(id0));
    if (_mm512_cmpgt_epu32_mask(slot, fifteen) == 0) {
      const int32_t* t = table + id0;
      // Modulo 2^32, exact (see IndexStream).
      left = _mm512_add_epi32(near_entry(t, kTabLeft, slot), _mm512_mullo_epi32(near_entry(t, kTabBx, slot), column));
      top = _mm512_add_epi32(near_entry(t, kTabTop, slot), _mm512_mullo_epi32(near_entry(t, kTabBy, slot), column));
      widths = near_entry(t, kTabWidths, slot);
      recips = near_entry(t, kTabRecips, slot);
    } else {
      const __mmask16 upper = _mm512_test_epi32_mask(id, _mm512_set1_epi32(32));
      left = _mm512_add_epi32(table_entry(table, kTabLeft, id, upper), _mm512_mullo_epi32(table_entry(table, kTabBx, id, upper), column));
      top = _mm512_add_epi32(table_entry(table, kTabTop, id, upper), _mm512_mullo_epi32(table_entry(table, kTabBy, id, upper), column));
      widths = table_entry(table, kTabWidths, id, upper);
      recips = table_entry(table, kTabRecips, id, upper);
    }
    const __m512i wx = _mm512_and_si512(widths, _mm512_set1_epi32(0xFFFF)), wy = _mm512_srli_epi32(widths, 16);
    const __m512i rx = _mm512_shuffle_epi8(recips, _mm512_broadcast_i32x4(low_halves()));
    const __m512i ry = _mm512_shuffle_epi8(recips, _mm512_broadcast_i32x4(high_halves()));
    const __m512i i0 = _mm512_srai_epi32(left, kCoordBits), j0 = _mm512_srai_epi32(top, kCoordBits);
    const __m512i imin = quarter_min(i0), jmin = quarter_min(j0);
    const __m512i rel = _mm512_sub_epi32(i0, imin), jd = _mm512_sub_epi32(j0, jmin);
    const __mmask16 far = _mm512_cmpgt_epi32_mask(rel, max_rel) | _mm512_cmpgt_epi32_mask(jd, one);
    const __mmask16 edge = _mm512_cmpgt_epu32_mask(imin, last_base_v);  // unsigned: negative bases too
    // A quarter starting at -16..-1 or width-15..width reads the apron.
    const __mmask16 beyond = _mm512_cmplt_epi32_mask(imin, _mm512_set1_epi32(-16)) |
                             _mm512_cmpgt_epi32_mask(imin, _mm512_set1_epi32(src[0].width));
    const bool rows_ok = far == 0 && loads_fit && (edge == 0 || (aprons && beyond == 0));
    if (!rows_ok) {
      const __mmask16 outside = _mm512_cmplt_epi32_mask(i0, zero) | _mm512_cmpgt_epi32_mask(i0, last_i0_v);
      if (outside != 0) {
        alignas(64) int32_t l[16], t[16], w[16], r[16];
        _mm512_store_si512(l, left);
        _mm512_store_si512(t, top);
        _mm512_store_si512(w, widths);
        _mm512_store_si512(r, recips);
        group_scalar16<NP>(x, cov, l, t, w, r, src, out);
        continue;
      }
    }
    __m512i wlo, whi, wyk[NY];
    x_weights16<NX>(left, wx, rx, &wlo, &whi);
    y_weights16<NY>(top, wy, ry, wyk);
    if (rows_ok) {
      const __m512i control = _mm512_add_epi32(_mm512_mullo_epi32(rel, byte_splat), byte_ramp);
      // Branch-free (whether some lane starts a row lower is as good as
      // random under a shear): the blend with an empty mask is the
      // identity. The first NY rows are always filtered, the extra row only
      // when some lane weights it: a data-dependent row count cost more in
      // mispredictions than the zero-weight rows it skipped.
      const __mmask16 lower = _mm512_cmpeq_epi32_mask(jd, one);
      __m512i wrow[NY + 1];
      for (int r = 0; r <= NY; ++r) {
        const __m512i own = r < NY ? wyk[r] : zero, shifted = r > 0 ? wyk[r - 1] : zero;
        wrow[r] = _mm512_mask_blend_epi32(lower, own, shifted);
      }
      const int rows = _mm512_test_epi32_mask(wrow[NY], wrow[NY]) != 0 ? NY + 1 : NY;
      const bool interior = rows_fit && edge == 0 && _mm512_cmpgt_epu32_mask(jmin, last_interior_v) == 0;
      __m128i bytes[NP];
      if (interior) {
        // Byte offsets of each quarter's first row (lanes 0, 4, 8, 12),
        // taken out by register moves: read back from a vector store, they
        // would wait for it (no store-to-load forwarding from part of a
        // wide store).
        const __m512i off = _mm512_add_epi32(_mm512_mullo_epi32(jmin, stride_v), imin);
        const std::ptrdiff_t o0 = _mm_cvtsi128_si32(_mm512_castsi512_si128(off));
        const std::ptrdiff_t o1 = _mm_cvtsi128_si32(_mm512_extracti32x4_epi32(off, 1));
        const std::ptrdiff_t o2 = _mm_cvtsi128_si32(_mm512_extracti32x4_epi32(off, 2));
        const std::ptrdiff_t o3 = _mm_cvtsi128_si32(_mm512_extracti32x4_epi32(off, 3));
        for (int p = 0; p < NP; ++p) {
          // The next output row's new source row (software prefetch, as in
          // vertical_sums), addressed as an integer: it may be one past the
          // plane, where a prefetch does not fault.
          const std::uintptr_t next = reinterpret_cast<std::uintptr_t>(base[p]) + (NY + 1) * stride;
          _mm_prefetch(reinterpret_cast<const char*>(next + o0), _MM_HINT_T0);
          _mm_prefetch(reinterpret_cast<const char*>(next + o3 + 15), _MM_HINT_T0);
          __m512i acc_lo = zero, acc_hi = zero;
#pragma GCC unroll 8
          for (int r = 0; r <= NY; ++r) {
            if (r >= rows) break;
            const uint8_t* b = base[p] + r * stride;
            __m512i raw = _mm512_castsi128_si512(_mm_loadu_si128(reinterpret_cast<const __m128i*>(b + o0)));
            raw = _mm512_inserti32x4(raw, _mm_loadu_si128(reinterpret_cast<const __m128i*>(b + o1)), 1);
            raw = _mm512_inserti32x4(raw, _mm_loadu_si128(reinterpret_cast<const __m128i*>(b + o2)), 2);
            raw = _mm512_inserti32x4(raw, _mm_loadu_si128(reinterpret_cast<const __m128i*>(b + o3)), 3);
            accumulate16(_mm512_shuffle_epi8(raw, control), wlo, whi, wrow[r], &acc_lo, &acc_hi);
          }
          bytes[p] = finish16(acc_lo, acc_hi);
        }
      } else {
        // Near the top or bottom (rows clamp) or the left or right edge
        // (quarters read the apron): each quarter's rows addressed alone.
        alignas(64) int32_t iq[16], jq[16];
        _mm512_store_si512(iq, imin);
        _mm512_store_si512(jq, jmin);
        for (int p = 0; p < NP; ++p) {
          const uint8_t* start[4];
          std::ptrdiff_t pitch[4];
          for (int q = 0; q < 4; ++q) {
            const int i = iq[4 * q];
            if (i < 0) {
              start[q] = src[p].apron + (i + 16);
              pitch[q] = kApron;
            } else if (i > src[p].width - 16) {
              start[q] = src[p].apron + (i - (src[p].width - 16) + 32);
              pitch[q] = kApron;
            } else {
              start[q] = base[p] + i;
              pitch[q] = stride;
            }
          }
          __m512i acc_lo = zero, acc_hi = zero;
          for (int r = 0; r < rows; ++r) {
            const uint8_t* at[4];
            for (int q = 0; q < 4; ++q) at[q] = start[q] + std::clamp(jq[4 * q] + r, 0, last_row) * pitch[q];
            __m512i raw = _mm512_castsi128_si512(_mm_loadu_si128(reinterpret_cast<const __m128i*>(at[0])));
            raw = _mm512_inserti32x4(raw, _mm_loadu_si128(reinterpret_cast<const __m128i*>(at[1])), 1);
            raw = _mm512_inserti32x4(raw, _mm_loadu_si128(reinterpret_cast<const __m128i*>(at[2])), 2);
            raw = _mm512_inserti32x4(raw, _mm_loadu_si128(reinterpret_cast<const __m128i*>(at[3])), 3);
            accumulate16(_mm512_shuffle_epi8(raw, control), wlo, whi, wrow[r], &acc_lo, &acc_hi);
          }
          bytes[p] = finish16(acc_lo, acc_hi);
        }
      }
      for (int p = 0; p < NP; ++p) _mm_mask_storeu_epi8(out[p] + x, cov, bytes[p]);
    } else {
      // Scattered boxes: a 32-bit gather of each lane's 4 taps per box row.
      __m512i index[NY];
      for (int r = 0; r < NY; ++r) {
        const __m512i row = _mm512_min_epi32(_mm512_max_epi32(_mm512_add_epi32(j0, _mm512_set1_epi32(r)), zero), last_row_v);
        index[r] = _mm512_add_epi32(_mm512_mullo_epi32(row, stride_v), i0);
      }
      for (int p = 0; p < NP; ++p) {
        __m512i acc_lo = zero, acc_hi = zero;
        for (int r = 0; r < NY; ++r)
          accumulate16(_mm512_i32gather_epi32(index[r], base[p], 1), wlo, whi, wyk[r], &acc_lo, &acc_hi);
        _mm_mask_storeu_epi8(out[p] + x, cov, finish16(acc_lo, acc_hi));
      }
    }
  }
}

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

using RowFilter = void (*)(const RowStream&, int, int, const PlaneSource*, uint8_t* const*);
using RowFilter16 = void (*)(const IndexStream&, int, int, const PlaneSource*, uint8_t* const*);

template <int NP>
RowFilter pick_row_filter(int nx, int ny) {
  static constexpr RowFilter table[3][3] = {
      {filter_row<2, 2, NP>, filter_row<2, 3, NP>, filter_row<2, 4, NP>},
      {filter_row<3, 2, NP>, filter_row<3, 3, NP>, filter_row<3, 4, NP>},
      {filter_row<4, 2, NP>, filter_row<4, 3, NP>, filter_row<4, 4, NP>}};
  return table[nx - 2][ny - 2];
}

template <int NP>
RowFilter16 pick_row_filter16(int nx, int ny) {
  static constexpr RowFilter16 table[3][3] = {
      {filter_row16<2, 2, NP>, filter_row16<2, 3, NP>, filter_row16<2, 4, NP>},
      {filter_row16<3, 2, NP>, filter_row16<3, 3, NP>, filter_row16<3, 4, NP>},
      {filter_row16<4, 2, NP>, filter_row16<4, 3, NP>, filter_row16<4, 4, NP>}};
  return table[nx - 2][ny - 2];
}

bool cpu_has_avx2() {
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
}

bool cpu_has_evex() {
  static const bool has = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("avx512f") &&
                          __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512bw") &&
                          __builtin_cpu_supports("avx512dq");
  return has;
}

// True when every box edge of the triangle's sample box fits int32 with
// room to spare (stage A steps them in int32, up to 16 lanes past a span).
bool fits_int32(const PlaneMap& m, const SampleBox& box) {
  constexpr int64_t kLimit = int64_t{1} << 30;
  if (std::abs(m.bx) > (int64_t{1} << 26) || std::abs(m.by) > (int64_t{1} << 26)) return false;
  const int is[2] = {box.i0, box.i1 + 16}, ks[2] = {box.k0, box.k1};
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
  bool separable[2];  // AVX-512: a vector triangle whose spans may be separable (separable_candidate)
};

class Batcher {
 public:
  // `streams`: the row stream for luma and chroma (AVX2 kernels), or
  // `ids`, the index streams (AVX-512 kernels), or neither for the
  // portable path.
  // `apron`: apron_bytes(source size) bytes for the AVX-512 kernels, or null.
  // `axis`: the AxisCache of each plane group for the AVX-512 kernels, or null.
  Batcher(const Image420& source, Image420& out, const RowStream* streams, const IndexStream* ids, uint8_t* apron,
          AxisCache* axis)
      : out_(out), streams_(streams), ids_(ids), axis_(axis) {
    const Size out_stored{out.width(), out.height()};
    grids_[0] = plane_grid(out_stored, 0);
    grids_[1] = plane_grid(out_stored, 1);
    for (int p = 0; p < Image420::kPlanes; ++p) {
      planes_[p] = {source.data(p), source.stride(p), source.plane_width(p), source.plane_height(p)};
      if (apron && planes_[p].width >= 16) {
        // Once per frame: 64 bytes per source row, next to nothing.
        fill_apron(planes_[p].base, planes_[p].stride, planes_[p].width, planes_[p].height, apron);
        planes_[p].apron = apron;
      }
      if (apron) apron += static_cast<std::size_t>(planes_[p].height) * kApron;
    }
  }

  void add(const Triangle& t) {
    id_of_[count_] = static_cast<uint8_t>(in_part_ * kEvexRows + part_);
    index_of_id_[id_of_[count_]] = static_cast<uint8_t>(count_);
    ++in_part_;
    BatchEntry& b = entries_[count_++];
    b.t = t;
    for (int group = 0; group < 2; ++group) {
      const PlaneGrid& g = grids_[group];
      b.vector[group] = b.separable[group] = false;
      if (!triangle_box(b.t, g, &b.box[group])) {
        b.box[group] = SampleBox{0, -1, 0, -1};
        continue;
      }
      b.map[group] = make_plane_map(b.t, g, b.box[group]);
      const PlaneMap& m = b.map[group];
      b.vector[group] = (streams_ || ids_) && m.fx.taps <= 4 && m.fy.taps <= 4 && planes_[group].width >= 4 &&
                        fits_int32(m, b.box[group]);
      b.separable[group] = ids_ && b.vector[group] && separable_candidate(m, b.box[group], planes_[group].width);
    }
    if (ids_ ? in_part_ == kEvexPart : count_ == kBatch) flush();
  }

  // The end of a mesh row: the AVX-512 kernels' batches span kEvexRows.
  void end_mesh_row() {
    if (!ids_ || part_ + 1 == kEvexRows) {
      flush();
    } else if (in_part_ > 0) {
      ++part_;
      in_part_ = 0;
    }
  }

  void flush() {
    for (int group = 0; group < 2; ++group) draw(group);
    count_ = 0;
    part_ = in_part_ = 0;
  }

  int64_t covered() const { return covered_; }

 private:
  using StreamSpan = void (*)(const RowStream&, int, int, int32_t, int32_t, int32_t, int32_t, const AxisFilter&,
                              const AxisFilter&);

  void draw(int group) {
    if (ids_) {
      // Separable runs only in batches whose vector triangles all may be
      // drawn so (the axis-aligned meshes): where only some are (the top
      // and bottom mesh rows of a warp, whose boundary edge makes by = 0),
      // stage B filters as many groups of 16 as without them, so drawing
      // those spans separably only adds work (measured: about 5% of the
      // warp case's time).
      bool separable = false, all = true;
      for (int b = 0; b < count_; ++b) {
        const BatchEntry& e = entries_[b];
        if (!e.vector[group] || e.box[group].i0 > e.box[group].i1) continue;
        separable = separable || e.separable[group];
        all = all && e.separable[group];
      }
      // Axis-aligned batches (AxisCache) a whole row at once; otherwise
      // the separable runs.
      const int rows = separable && all && axis_ ? axis_prepare(group) : kGeneral;
      if (rows == kAxisRows) draw16<kAxisRows>(group);
      else if (rows == kTopRows) draw16<kTopRows>(group);
      else if (separable && all) draw16<kRuns>(group);
      else draw16<kGeneral>(group);
    }
    else if (!streams_) draw_rows<stream_span>(group);  // the portable path never streams
    else draw8(group);
  }
  // The row walk compiled with each stage A writer inlined: per span the
  // call and its set-up were a large part of stage A.
  SR_AVX2 __attribute__((noinline)) void draw8(int group) { draw_rows<stream_span>(group); }

// (The GCC 12 header false positive of filter_row16, see there.)
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
  // draw16's modes: stage B (filter_row16) for every row, separable runs,
  // whole rows (AxisCache: top_row, axis_row; a row they refuse goes to
  // filter_row16).
  enum : int { kGeneral, kRuns, kTopRows, kAxisRows };

  // The row walk of the AVX-512 kernels (IndexStream), with the span
  // walkers of the whole batch stepped together: SpanWalker's DDA (the same
  // integers) in 8 int64 lanes, one triangle a lane, in the drawing order.
  // A chunk of 8 lanes starts at the first row any of its triangles
  // covers and is stepped every row after it (a triangle's rows outside
  // its box are stepped but not used: the DDA is exact from any start
  // row). Per span the scalar loop then only writes the triangle's id into
  // the row's bytes; the table's box edges at column 0 are stepped by cx,
  // cy modulo 2^32 (exact, see IndexStream).
  template <int kMode>
  SR_AVX512 __attribute__((noinline)) void draw16(int group) {
    constexpr bool kSeparable = kMode == kRuns;
    const PlaneGrid& g = grids_[group];
    const IndexStream& s = ids_[group];
    int32_t* const table = s.table;
    const bool odd_rows = (int64_t{g.height} << g.shift) > g.luma_height;
    int k_begin = g.height, k_end = -1;
    for (int b = 0; b < count_; ++b) {
      const SampleBox& box = entries_[b].box[group];
      if (box.i0 > box.i1) continue;
      k_begin = std::min(k_begin, box.k0);
      k_end = std::max(k_end, box.k1);
    }
    if (k_begin > k_end) return;
    const int chunks = (count_ + 7) / 8;
    bool any_special = false;
    for (int c = 0; c < chunks; ++c) {
      chunk_k0_[c] = g.height;
      chunk_k1_[c] = -1;
    }
    std::fill_n(step_left_, kEvexBatch, 0);
    std::fill_n(step_top_, kEvexBatch, 0);
    for (int b = 0; b < chunks * 8; ++b) {
      const bool has = b < count_ && entries_[b].box[group].i0 <= entries_[b].box[group].i1;
      const uint64_t bit = uint64_t{1} << (b & 7);
      for (int e = 0; e < 3; ++e) {
        lane_hi_[e][b / 8] &= static_cast<uint8_t>(~bit);
        lane_lo_[e][b / 8] &= static_cast<uint8_t>(~bit);
        lane_flat_[e][b / 8] &= static_cast<uint8_t>(~bit);
      }
      if (!has) {  // a lane that stays empty
        row_k0_[b] = g.height;
        row_k1_[b] = -1;
        lane_lb_[b] = 0;
        lane_hb_[b] = -1;
        for (int e = 0; e < 3; ++e) {
          wq_[e][b] = wr_[e][b] = wdq_[e][b] = wdr_[e][b] = wn_[e][b] = wdn_[e][b] = 0;
          wd_[e][b] = 1;
        }
        continue;
      }
      const BatchEntry& en = entries_[b];
      const SampleBox& box = en.box[group];
      SpanWalker& w = walkers_[b];
      w.init(en.t, g, box);
      any_special = any_special || w.special_col;
      row_k0_[b] = box.k0;
      row_k1_[b] = box.k1;
      chunk_k0_[b / 8] = std::min(chunk_k0_[b / 8], box.k0);
      chunk_k1_[b / 8] = std::max(chunk_k1_[b / 8], box.k1);
      lane_lb_[b] = box.i0;
      lane_hb_[b] = w.regular_i1;
      for (int e = 0; e < 3; ++e) {
        wd_[e][b] = w.d[e];
        wdq_[e][b] = w.dq[e];
        wdr_[e][b] = w.dr[e];
        wdn_[e][b] = w.e.dx[e] * w.pitch;
        if (w.e.dy[e] > 0) lane_hi_[e][b / 8] |= static_cast<uint8_t>(bit);
        if (w.e.dy[e] < 0) lane_lo_[e][b / 8] |= static_cast<uint8_t>(bit);
        if (w.e.dy[e] == 0) lane_flat_[e][b / 8] |= static_cast<uint8_t>(bit);
      }
      if (en.vector[group]) {
        const int id = id_of_[b];
        const PlaneMap& m = en.map[group];
        table[kTabLeft * kTabStride + id] = static_cast<int32_t>(static_cast<uint32_t>(m.left(0, k_begin)));
        table[kTabTop * kTabStride + id] = static_cast<int32_t>(static_cast<uint32_t>(m.top(0, k_begin)));
        step_left_[id] = static_cast<int32_t>(static_cast<uint32_t>(m.cx));
        step_top_[id] = static_cast<int32_t>(static_cast<uint32_t>(m.cy));
        table[kTabBx * kTabStride + id] = static_cast<int32_t>(m.bx);
        table[kTabBy * kTabStride + id] = static_cast<int32_t>(m.by);
        table[kTabWidths * kTabStride + id] = pack16(m.fx.width, m.fy.width);
        table[kTabRecips * kTabStride + id] = pack16(m.fx.recip / 2, m.fy.recip / 2);
        lane_taps_[b] = static_cast<int8_t>(m.fx.taps | m.fy.taps << 4);
      } else {
        lane_taps_[b] = 0;  // drawn directly
      }
    }
    // Each chunk's lanes start at the chunk's first row.
    for (int b = 0; b < count_; ++b)
      if (row_k0_[b] <= row_k1_[b]) set_lane_row(b, chunk_k0_[b / 8]);
    const __m512i zero = _mm512_setzero_si512(), one = _mm512_set1_epi64(1);
    SpanJob job;
    job.src = &planes_[group];
    job.nplanes = group == 0 ? 1 : 2;
    int64_t covered = 0;  // (a local: covered_ would be stored every span)
    for (int k = k_begin; k <= k_end; ++k) {
      if (k > k_begin)
        for (int c = 0; c < kEvexBatch / 16; ++c) {
          int32_t* l = table + kTabLeft * kTabStride + 16 * c;
          int32_t* t = table + kTabTop * kTabStride + 16 * c;
          _mm512_storeu_si512(l, _mm512_add_epi32(_mm512_loadu_si512(l), _mm512_load_si512(&step_left_[16 * c])));
          _mm512_storeu_si512(t, _mm512_add_epi32(_mm512_loadu_si512(t), _mm512_load_si512(&step_top_[16 * c])));
        }
      const bool odd_last = odd_rows && k == g.height - 1;
      for (int c = 0; c < chunks; ++c) {
        if (k < chunk_k0_[c] || k > chunk_k1_[c]) continue;
        if (k > chunk_k0_[c])
          // One row down: SpanWalker::row's DDA step.
          for (int e = 0; e < 3; ++e) {
            __m512i r = _mm512_add_epi64(_mm512_load_si512(&wr_[e][8 * c]), _mm512_load_si512(&wdr_[e][8 * c]));
            const __m512i d = _mm512_load_si512(&wd_[e][8 * c]);
            const __mmask8 carry = _mm512_cmpge_epi64_mask(r, d);
            __m512i q = _mm512_add_epi64(_mm512_load_si512(&wq_[e][8 * c]), _mm512_load_si512(&wdq_[e][8 * c]));
            q = _mm512_mask_add_epi64(q, carry, q, one);
            r = _mm512_mask_sub_epi64(r, carry, r, d);
            _mm512_store_si512(&wq_[e][8 * c], q);
            _mm512_store_si512(&wr_[e][8 * c], r);
            _mm512_store_si512(&wn_[e][8 * c],
                               _mm512_add_epi64(_mm512_load_si512(&wn_[e][8 * c]), _mm512_load_si512(&wdn_[e][8 * c])));
          }
        // The last row of an odd chroma plane is tested off its centre: its
        // edge values anew, as SpanWalker does (the DDA is not used after it).
        if (odd_last)
          for (int b = 8 * c; b < std::min(count_, 8 * c + 8); ++b)
            if (row_k0_[b] <= k && k <= row_k1_[b]) set_lane_row(b, k);
        __m512i l = _mm512_load_si512(&lane_lb_[8 * c]), h = _mm512_load_si512(&lane_hb_[8 * c]);
        const __m512i h_bound = h;
        __mmask8 outside = 0;
        for (int e = 0; e < 3; ++e) {
          const __m512i q = _mm512_load_si512(&wq_[e][8 * c]);
          h = _mm512_mask_min_epi64(h, lane_hi_[e][c], h, q);
          l = _mm512_mask_max_epi64(l, lane_lo_[e][c], l, _mm512_sub_epi64(zero, q));
          outside |= _mm512_mask_cmplt_epi64_mask(lane_flat_[e][c], _mm512_load_si512(&wn_[e][8 * c]), zero);
        }
        // In int32: lo in box.i0 .. hb + 1, hi in lo - 1 .. hb (lo > hi: empty).
        l = _mm512_min_epi64(l, _mm512_add_epi64(h_bound, one));
        const __m512i l1 = _mm512_sub_epi64(l, one);
        h = _mm512_mask_mov_epi64(_mm512_max_epi64(h, l1), outside, l1);
        _mm256_store_si256(reinterpret_cast<__m256i*>(&span_lo_[8 * c]), _mm512_cvtepi64_epi32(l));
        _mm256_store_si256(reinterpret_cast<__m256i*>(&span_hi_[8 * c]), _mm512_cvtepi64_epi32(h));
      }
      for (int p = 0; p < job.nplanes; ++p) job.dst[p] = out_.row(group + p, k);
      int x_begin = g.width, x_end = 0, taps = 0x22;
      // The separable run drawn last, not yet written (SepSpan): drawn
      // before any other span of the row is handled, so the drawing order
      // (the last writer of a folded sample) is kept.
      SepSpan run{};
      bool pending = false;
      for (int b = 0; b < count_; ++b) {
        if (k < row_k0_[b] || k > row_k1_[b]) continue;
        const int lo = span_lo_[b], hi = span_hi_[b];
        const bool special = any_special && walkers_[b].special_col && walkers_[b].special_at(k);
        if (lo > hi && !special) continue;
        const int64_t hits = (lo <= hi ? hi - lo + 1 : 0) + (special ? 1 : 0);
        const BatchEntry& e = entries_[b];
        if (group == 0) covered += e.t.sign * hits;
        if (lane_taps_[b] != 0) {
          // (Both tap counts in one byte: 2..4 each, so max of the nibbles.)
          const int t = lane_taps_[b];
          const uint8_t id = id_of_[b];
          taps = std::max(taps & 0xF, t & 0xF) | std::max(taps & 0xF0, t & 0xF0);
          if (lo <= hi) {
            const PlaneMap& m = e.map[group];
            bool direct = false;
            if (kSeparable && e.separable[group]) {
              const SepSpan span{lo, hi - lo + 1, m.left(lo, k), m.bx, m.top(lo, k), m.by, &m.fx, &m.fy};
              SepSpan longer;
              if (pending && join(run, span, &longer)) {
                if (separable_ok(longer, job.src[0])) {
                  run = longer;
                  direct = true;
                }
              }
              if (!direct) {
                if (kSeparable) flush_separable(group, job, s, run, pending);
                if (separable_ok(span, job.src[0])) {
                  run = span;
                  pending = direct = true;
                }
              }
            }
            if (!direct) {
              if (kSeparable) flush_separable(group, job, s, run, pending);
              fill_ids(s.ids + lo, hi - lo + 1, id);
              x_begin = std::min(x_begin, lo);
              x_end = std::max(x_end, hi + 1);
            }
          }
          if (special) {
            if (kSeparable) flush_separable(group, job, s, run, pending);
            s.ids[g.width - 1] = id;
            x_begin = std::min(x_begin, g.width - 1);
            x_end = g.width;
          }
        } else {
          if (kSeparable) flush_separable(group, job, s, run, pending);
          const PlaneMap& m = e.map[group];
          for (int part = 0; part < 2; ++part) {
            int first, count;
            if (part == 0) {
              if (lo > hi) continue;
              first = lo;
              count = hi - lo + 1;
            } else {
              if (!special) continue;
              first = g.width - 1;
              count = 1;
            }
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
            fill_ids(s.ids + first, count, kNoTriangle);
          }
        }
      }
      if (kSeparable) flush_separable(group, job, s, run, pending);
      if (x_begin < x_end) {
        if (kMode == kAxisRows &&
            (group == 0 ? axis_row<1>(group, k, x_begin, x_end, job.dst) : axis_row<2>(group, k, x_begin, x_end, job.dst)))
          continue;
        if (kMode == kTopRows &&
            (group == 0 ? top_row<1>(group, k, x_begin, x_end, job.dst) : top_row<2>(group, k, x_begin, x_end, job.dst)))
          continue;
        const int nx = taps & 0xF, ny = taps >> 4;
        const RowFilter16 filter = group == 0 ? pick_row_filter16<1>(nx, ny) : pick_row_filter16<2>(nx, ny);
        filter(s, x_begin, x_end, job.src, job.dst);
      }
    }
    covered_ += covered;
  }
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

// (The GCC 12 header false positive of filter_row16, see there.)
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
  // How the batch's rows may be drawn (AxisCache): kTopRows when every
  // triangle is a vector one with by == 0 and the same top edge and y
  // filter (each output row's box rows and y weights are shared), then
  // kAxisRows when moreover cx == 0 everywhere and the column cache could
  // be built (every group's taps within one 32-column window of padded v);
  // else kGeneral. Sets the cache up.
  SR_AVX512 __attribute__((noinline)) int axis_prepare(int group) {
    AxisCache& a = axis_[group];
    const PlaneGrid& g = grids_[group];
    const int sw = planes_[group].width;
    bool have = false, columns = true;
    int64_t cmin = INT64_MAX, cmax = INT64_MIN;
    for (int b = 0; b < count_; ++b) {
      const BatchEntry& e = entries_[b];
      const SampleBox& box = e.box[group];
      if (box.i0 > box.i1) continue;
      const PlaneMap& m = e.map[group];
      if (!e.vector[group] || m.by != 0) return kGeneral;
      columns = columns && m.cx == 0;
      // The columns the triangle's taps can read: left is affine, so its
      // extremes are at the box's corners.
      for (int i : {box.i0, box.i1})
        for (int k : {box.k0, box.k1}) {
          const int64_t first = m.left(i, k) >> kCoordBits;
          cmin = std::min(cmin, first);
          cmax = std::max(cmax, first + m.fx.taps - 1);
        }
      const int64_t top_c = m.ay - m.cy * m.ka - m.fy.half;
      if (!have) {
        a.top_c = top_c;
        a.cy = m.cy;
        a.fy = m.fy;
        have = true;
      } else if (top_c != a.top_c || m.cy != a.cy || !same_filter(m.fy, a.fy)) {
        return kGeneral;
      }
    }
    if (!have) return kGeneral;
    set_columns(a, cmin, cmax, sw);
    if (!columns) return kTopRows;
    const int width = g.width, n16 = (width + 15) / 16;
    std::fill_n(a.col_owner, n16 * 16, kNoTriangle);
    std::fill_n(a.check, n16 * 16, kNoTriangle);
    cmin = INT64_MAX;
    cmax = INT64_MIN;
    const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    const __m128i none = _mm_set1_epi8(static_cast<char>(kNoTriangle));
    for (int b = 0; b < count_; ++b) {
      const BatchEntry& e = entries_[b];
      const SampleBox& box = e.box[group];
      if (box.i0 > box.i1) continue;
      const PlaneMap& m = e.map[group];
      // The columns whose test coordinate (increasing with the column)
      // lies within the triangle's snapped x extent: h0..h1.
      int h0 = box.i0, h1 = box.i1;
      while (h0 <= h1 && g.test_coordinate(h0, g.luma_width) < e.t.min_x) ++h0;
      while (h1 >= h0 && g.test_coordinate(h1, g.luma_width) > e.t.max_x) --h1;
      if (h0 > h1) continue;
      // left is increasing in the column (bx >= 0, separable_candidate).
      cmin = std::min(cmin, m.left(h0, m.ka) >> kCoordBits);
      cmax = std::max(cmax, (m.left(h1, m.ka) >> kCoordBits) + m.fx.taps - 1);
      const __m512i fx = _mm512_set1_epi32(pack16(m.fx.width, m.fx.recip / 2));
      const __m128i id = _mm_set1_epi8(static_cast<char>(id_of_[b]));
      // In int32 modulo 2^32: exact, the values fit (fits_int32).
      const __m512i left0 = _mm512_add_epi32(_mm512_set1_epi32(static_cast<int32_t>(m.left(h0, m.ka))),
                                             _mm512_mullo_epi32(lane, _mm512_set1_epi32(static_cast<int32_t>(m.bx))));
      for (int i = h0; i <= h1; i += 16) {
        const __mmask16 in = h1 - i >= 15 ? 0xFFFF : static_cast<__mmask16>((1u << (h1 - i + 1)) - 1);
        const __m512i left = _mm512_add_epi32(left0, _mm512_set1_epi32(static_cast<int32_t>(static_cast<uint32_t>(m.bx) * static_cast<uint32_t>(i - h0))));
        const __m128i owner = _mm_loadu_si128(reinterpret_cast<const __m128i*>(a.col_owner + i));
        const __m128i check = _mm_loadu_si128(reinterpret_cast<const __m128i*>(a.check + i));
        // Another map reaches the column (or did): the owner decides.
        const __mmask16 other = _mm_cmpneq_epi8_mask(owner, none) &
                                (_mm512_cmpneq_epi32_mask(left, _mm512_loadu_si512(a.col_left + i)) |
                                 _mm512_cmpneq_epi32_mask(fx, _mm512_loadu_si512(a.col_fx + i)));
        const __mmask16 marked = (other | _mm_cmpneq_epi8_mask(check, none)) & in;
        _mm_mask_storeu_epi8(a.check + i, marked, id);
        _mm_mask_storeu_epi8(a.col_owner + i, in, id);
        _mm512_mask_storeu_epi32(a.col_left + i, in, left);
        _mm512_mask_storeu_epi32(a.col_fx + i, in, fx);
      }
    }
    if (cmin > cmax) return kTopRows;
    // Columns no triangle reaches are never covered: give them a
    // neighbour's map, so that their group's window stays tight.
    int last = -1;
    for (int i = 0; i < n16 * 16; ++i) {
      if (i < width && a.col_owner[i] != kNoTriangle) {
        if (last < 0)
          for (int j = 0; j < i; ++j) {
            a.col_left[j] = a.col_left[i];
            a.col_fx[j] = a.col_fx[i];
          }
        last = i;
      } else if (last >= 0) {
        a.col_left[i] = a.col_left[last];
        a.col_fx[i] = a.col_fx[last];
      }
    }
    set_columns(a, cmin, cmax, sw);
    for (int q = 0; q < n16; ++q) {
      const __m512i left = _mm512_loadu_si512(a.col_left + 16 * q);
      const __m512i fx = _mm512_loadu_si512(a.col_fx + 16 * q);
      const __m512i wx = _mm512_and_si512(fx, _mm512_set1_epi32(0xFFFF));
      const __m512i rx = _mm512_shuffle_epi8(fx, _mm512_broadcast_i32x4(high_halves()));
      __m512i w01, w23;
      x_pairs16(left, wx, rx, &w01, &w23);
      const __m512i first = _mm512_srai_epi32(left, kCoordBits);
      const int ws = _mm512_reduce_min_epi32(first);
      const __m512i rel = _mm512_sub_epi32(first, _mm512_set1_epi32(ws));
      // Taps 0..3 of every lane inside the window ws .. ws + 31, which lies
      // in padded v (columns -kAxisPad .. sw + kAxisPad - 1).
      if (_mm512_reduce_max_epi32(rel) > 28 || ws < -kAxisPad || ws > sw) return kTopRows;
      _mm512_storeu_si512(a.w01 + 16 * q, w01);
      _mm512_storeu_si512(a.w23 + 16 * q, w23);
      _mm512_storeu_si512(a.idx01 + 16 * q, _mm512_add_epi32(_mm512_mullo_epi32(rel, _mm512_set1_epi32(0x10001)),
                                                              _mm512_set1_epi32(0x10000)));
      a.ws[q] = ws;
    }
    return kAxisRows;
  }

  // The source columns cmin..cmax (taps, not yet clamped) as the range of
  // v computed per row: clamped to the plane (padding covers the rest).
  static void set_columns(AxisCache& a, int64_t cmin, int64_t cmax, int sw) {
    a.c0 = static_cast<int>(std::clamp<int64_t>(cmin, 0, sw - 1));
    a.c1 = static_cast<int>(std::clamp<int64_t>(cmax, 0, sw - 1));
  }

  // The row's y taps (AxisCache's common top edge) as box row offsets and
  // 16-bit weights, and v over the batch's columns and padding; false
  // (nothing done) when a y weight is negative (v would not fit 16 bits).
  template <int NP>
  SR_AVX512 inline __attribute__((always_inline)) bool vertical_sums(int group, int k) {
    const AxisCache& a = axis_[group];
    const PlaneSource* src = &planes_[group];
    AxisTaps ty;
    axis_taps(a.top_c + a.cy * k, a.fy, &ty);
    const int last_row = src[0].height - 1, sw = src[0].width;
    const std::ptrdiff_t stride = src[0].stride;
    std::ptrdiff_t row_off[kMaxTaps];
    __m512i wy[kMaxTaps];
    int rows = 0;
    for (int l = 0; l < a.fy.taps; ++l) {
      if (ty.weight[l] < 0) return false;
      if (ty.weight[l] == 0) continue;
      row_off[rows] = static_cast<std::ptrdiff_t>(std::clamp<int64_t>(ty.first + l, 0, last_row)) * stride;
      wy[rows] = _mm512_set1_epi16(static_cast<int16_t>(ty.weight[l]));
      ++rows;
    }
    // The source row after the box's last one: the next output row's new
    // row (software prefetch; the load latency of each new source row was
    // the largest cost of the vertical sums).
    const std::ptrdiff_t next_off =
        static_cast<std::ptrdiff_t>(std::clamp<int64_t>(ty.first + a.fy.taps, 0, last_row)) * stride;
    const __m512i flip = _mm512_set1_epi16(static_cast<int16_t>(0x8000));
    for (int p = 0; p < NP; ++p) {
      int16_t* v = a.v[p] + kAxisPad;
      const uint8_t* b = src[p].base;
      int c = a.c0;
      for (; c + 32 <= a.c1 + 1 || (c <= a.c1 && c + 32 <= sw); c += 32) {
        _mm_prefetch(reinterpret_cast<const char*>(b + next_off + c), _MM_HINT_T0);
        __m512i sum = _mm512_setzero_si512();
        for (int r = 0; r < rows; ++r) {
          const __m256i bytes = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(b + row_off[r] + c));
          sum = _mm512_add_epi16(sum, _mm512_mullo_epi16(_mm512_cvtepu8_epi16(bytes), wy[r]));
        }
        _mm512_storeu_si512(v + c, _mm512_xor_si512(sum, flip));
      }
      if (c <= a.c1) {  // the last columns of the plane: never past the row
        const __mmask32 in = static_cast<__mmask32>((uint64_t{1} << (sw - c)) - 1);
        __m512i sum = _mm512_setzero_si512();
        for (int r = 0; r < rows; ++r) {
          const __m256i bytes = _mm256_maskz_loadu_epi8(in, b + row_off[r] + c);
          sum = _mm512_add_epi16(sum, _mm512_mullo_epi16(_mm512_cvtepu8_epi16(bytes), wy[r]));
        }
        _mm512_storeu_si512(v + c, _mm512_xor_si512(sum, flip));
      }
      // Taps before column 0 or past the last read it (sample_box's clamp).
      if (a.c0 == 0) _mm512_storeu_si512(v - kAxisPad, _mm512_set1_epi16(v[0]));
      if (a.c1 == sw - 1) _mm512_storeu_si512(v + sw, _mm512_set1_epi16(v[sw - 1]));
    }
    return true;
  }

  // Sample i from v (vertical_sums) with the x filter of box edge `left`:
  // sample_box's integers (v[clamp(c)] is its clamped tap).
  SR_AVX512 inline uint8_t from_v(const int16_t* v, int sw, int64_t left, const AxisFilter& fx) {
    AxisTaps tx;
    axis_taps(left, fx, &tx);
    int64_t sum = 0;
    for (int t = 0; t < fx.taps; ++t)
      sum += int64_t{tx.weight[t]} * (static_cast<uint16_t>(v[std::clamp<int64_t>(tx.first + t, 0, sw - 1)]) ^ 0x8000);
    return static_cast<uint8_t>(std::clamp<int64_t>((sum + (1 << 15)) >> 16, 0, 255));
  }

  // Output row k of a kTopRows batch, samples x_begin..x_end-1 whose ids
  // are set; clears the ids. Per group of 16, each lane's box edge and x
  // filter from the IndexStream table as in filter_row16, x weights by
  // x_pairs16, then the taps of v as in axis_row; a group whose taps do
  // not fit one window (rare: a large bx) takes them lane by lane
  // (from_v). False (nothing done) as vertical_sums.
  template <int NP>
  SR_AVX512 __attribute__((noinline)) bool top_row(int group, int k, int x_begin, int x_end, uint8_t* const* dst) {
    if (!vertical_sums<NP>(group, k)) return false;
    const AxisCache& a = axis_[group];
    const int sw = planes_[group].width;
    const IndexStream& s = ids_[group];
    const int32_t* const table = s.table;
    const __m128i none = _mm_set1_epi8(static_cast<char>(kNoTriangle));
    const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    const __m512i fifteen = _mm512_set1_epi32(15), window = _mm512_set1_epi32(28);
    const __m512i bias = _mm512_set1_epi32((1 << 23) + (1 << 15));  // 2^15 * 256 back, and the rounding
    const __m512i two = _mm512_set1_epi32(0x20002);
    for (int x = x_begin & ~15; x < x_end; x += 16) {
      const __m128i id8 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(s.ids + x));
      const __mmask16 cov = _mm_cmpneq_epi8_mask(id8, none);
      if (cov == 0) continue;
      _mm_storeu_si128(reinterpret_cast<__m128i*>(s.ids + x), none);  // ready for the next row
      __m512i id = _mm512_cvtepu8_epi32(id8);
      __m512i column = _mm512_add_epi32(_mm512_set1_epi32(x), lane);
      if (cov != 0xFFFF) {  // as in filter_row16
        const int first = __builtin_ctz(cov);
        id = _mm512_mask_blend_epi32(cov, _mm512_permutexvar_epi32(_mm512_set1_epi32(first), id), id);
        column = _mm512_mask_blend_epi32(cov, _mm512_set1_epi32(x + first), column);
      }
      __m512i left, fx;
      const int id0 = std::max(_mm_cvtsi128_si32(_mm512_castsi512_si128(id)) - 1, 0);
      const __m512i slot = _mm512_sub_epi32(id, _mm512_set1_epi32(id0));
      if (_mm512_cmpgt_epu32_mask(slot, fifteen) == 0) {
        const int32_t* t = table + id0;
        left = _mm512_add_epi32(near_entry(t, kTabLeft, slot), _mm512_mullo_epi32(near_entry(t, kTabBx, slot), column));
        fx = _mm512_mask_blend_epi16(0xAAAAAAAAu, near_entry(t, kTabWidths, slot),
                                     _mm512_slli_epi32(near_entry(t, kTabRecips, slot), 16));
      } else {
        const __mmask16 upper = _mm512_test_epi32_mask(id, _mm512_set1_epi32(32));
        left = _mm512_add_epi32(table_entry(table, kTabLeft, id, upper),
                                _mm512_mullo_epi32(table_entry(table, kTabBx, id, upper), column));
        fx = _mm512_mask_blend_epi16(0xAAAAAAAAu, table_entry(table, kTabWidths, id, upper),
                                     _mm512_slli_epi32(table_entry(table, kTabRecips, id, upper), 16));
      }
      // fx: the x width | the x recip / 2 << 16, as AxisCache::col_fx.
      const __m512i first = _mm512_srai_epi32(left, kCoordBits);
      const int ws = _mm_cvtsi128_si32(_mm512_castsi512_si128(first));
      const __m512i rel = _mm512_sub_epi32(first, _mm512_set1_epi32(ws));
      if (_mm512_cmpgt_epu32_mask(rel, window) == 0 && ws >= -kAxisPad && ws <= sw) {
        __m512i w01, w23;
        x_pairs16(left, _mm512_and_si512(fx, _mm512_set1_epi32(0xFFFF)),
                  _mm512_shuffle_epi8(fx, _mm512_broadcast_i32x4(high_halves())), &w01, &w23);
        // Word 2j of lane j: rel, word 2j + 1: rel + 1 (rel <= 28: no carry).
        const __m512i idx01 = _mm512_add_epi32(_mm512_or_si512(rel, _mm512_slli_epi32(rel, 16)), _mm512_set1_epi32(0x10000));
        const __m512i idx23 = _mm512_add_epi32(idx01, two);
        for (int p = 0; p < NP; ++p) {
          const __m512i v = _mm512_loadu_si512(a.v[p] + kAxisPad + ws);
          __m512i acc = _mm512_add_epi32(_mm512_madd_epi16(_mm512_permutexvar_epi16(idx01, v), w01), bias);
          acc = _mm512_add_epi32(acc, _mm512_madd_epi16(_mm512_permutexvar_epi16(idx23, v), w23));
          const __m512i value = _mm512_max_epi32(_mm512_srai_epi32(acc, 16), _mm512_setzero_si512());
          if (cov == 0xFFFF) _mm_storeu_si128(reinterpret_cast<__m128i*>(dst[p] + x), narrow16(value));
          else _mm_mask_storeu_epi8(dst[p] + x, cov, narrow16(value));
        }
      } else {
        alignas(64) int32_t l[16], f[16];
        _mm512_store_si512(l, left);
        _mm512_store_si512(f, fx);
        for (int j = 0; j < 16; ++j) {
          if (((cov >> j) & 1) == 0) continue;
          const uint32_t w = static_cast<uint32_t>(f[j]);
          const AxisFilter filter = filter_of_width(static_cast<int32_t>(w & 0xFFFF), static_cast<int32_t>(2 * (w >> 16)));
          for (int p = 0; p < NP; ++p) dst[p][x + j] = from_v(a.v[p] + kAxisPad, sw, l[j], filter);
        }
      }
    }
    return true;
  }

  // Output row k of an axis-aligned batch (axis_prepare), samples
  // x_begin..x_end-1 whose ids are set; clears the ids. False (nothing
  // done) when the row's y weights include a negative one (v would not fit
  // 16 bits): filter_row16 then draws the row.
  template <int NP>
  SR_AVX512 __attribute__((noinline)) bool axis_row(int group, int k, int x_begin, int x_end, uint8_t* const* dst) {
    if (!vertical_sums<NP>(group, k)) return false;
    const AxisCache& a = axis_[group];
    const int sw = planes_[group].width;
    const IndexStream& s = ids_[group];
    const __m128i none = _mm_set1_epi8(static_cast<char>(kNoTriangle));
    const __m512i bias = _mm512_set1_epi32((1 << 23) + (1 << 15));  // 2^15 * 256 back, and the rounding
    const __m512i two = _mm512_set1_epi32(0x20002);
    for (int x = x_begin & ~15; x < x_end; x += 16) {
      const __m128i id8 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(s.ids + x));
      const __mmask16 cov = _mm_cmpneq_epi8_mask(id8, none);
      if (cov == 0) continue;
      const int q = x / 16;
      const __m512i idx01 = _mm512_loadu_si512(a.idx01 + x), idx23 = _mm512_add_epi32(idx01, two);
      const __m512i w01 = _mm512_loadu_si512(a.w01 + x), w23 = _mm512_loadu_si512(a.w23 + x);
      for (int p = 0; p < NP; ++p) {
        const __m512i v = _mm512_loadu_si512(a.v[p] + kAxisPad + a.ws[q]);
        __m512i acc = _mm512_add_epi32(_mm512_madd_epi16(_mm512_permutexvar_epi16(idx01, v), w01), bias);
        acc = _mm512_add_epi32(acc, _mm512_madd_epi16(_mm512_permutexvar_epi16(idx23, v), w23));
        const __m512i value = _mm512_max_epi32(_mm512_srai_epi32(acc, 16), _mm512_setzero_si512());
        if (cov == 0xFFFF) _mm_storeu_si128(reinterpret_cast<__m128i*>(dst[p] + x), narrow16(value));
        else _mm_mask_storeu_epi8(dst[p] + x, cov, narrow16(value));
      }
      // Samples whose owner's map is not the cached one (see AxisCache).
      const __m128i check = _mm_loadu_si128(reinterpret_cast<const __m128i*>(a.check + x));
      __mmask16 fix = cov & _mm_cmpneq_epi8_mask(check, none) & _mm_cmpneq_epi8_mask(check, id8);
      while (fix != 0) {
        const int lane = __builtin_ctz(fix);
        fix &= fix - 1;
        const int i = x + lane;
        const PlaneMap& m = entries_[batch_index(s.ids[i])].map[group];
        for (int p = 0; p < NP; ++p) dst[p][i] = from_v(a.v[p] + kAxisPad, sw, m.left(i, m.ka), m.fx);
      }
      _mm_storeu_si128(reinterpret_cast<__m128i*>(s.ids + x), none);  // ready for the next row
    }
    return true;
  }

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

  // The batch index of the triangle of id `id` (the inverse of id_of_).
  int batch_index(uint8_t id) const { return index_of_id_[id]; }

  // Draws the pending separable run (draw16), if any.
  SR_AVX512 inline __attribute__((always_inline)) void flush_separable(int group, const SpanJob& job,
                                                                       const IndexStream& s, const SepSpan& run,
                                                                       bool& pending) {
    if (!pending) return;
    if (group == 0) draw_separable16<1>(job.src, job.dst, run);
    else draw_separable16<2>(job.src, job.dst, run);
    // Drawn directly: an earlier streamed triangle's samples there lose.
    fill_ids(s.ids + run.lo, run.n, kNoTriangle);
    pending = false;
  }

  // Lane b's edge values at row k, from the row's test coordinate, as
  // SpanWalker::row computes them at a triangle's first row.
  void set_lane_row(int b, int k) {
    const SpanWalker& w = walkers_[b];
    const PlaneGrid& g = *w.g;
    const int64_t py = g.test_coordinate(k, g.luma_height);
    for (int e = 0; e < 3; ++e) {
      wn_[e][b] = w.e.row_value(*w.t, e, py) - w.e.dy[e] * w.offset;
      wq_[e][b] = wr_[e][b] = 0;
      if (w.d[e] != 0) {
        wq_[e][b] = floor_div(wn_[e][b], w.d[e]);
        wr_[e][b] = wn_[e][b] - wq_[e][b] * w.d[e];
      }
    }
  }

  template <StreamSpan kStream>
  inline __attribute__((always_inline)) void draw_rows(int group) {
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
            kStream(streams_[group], first, count, static_cast<int32_t>(m.left(first, k)),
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
            if (streams_) std::fill_n(streams_[group].widths + first, count, 0);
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
  const IndexStream* ids_;
  PlaneGrid grids_[2];
  PlaneSource planes_[3];
  static constexpr int kMaxBatch = kEvexBatch > kBatch ? kEvexBatch : kBatch;
  BatchEntry entries_[kMaxBatch];
  SpanWalker walkers_[kMaxBatch];
  uint8_t id_of_[kMaxBatch];  // draw16's id of each triangle of the batch
  uint8_t index_of_id_[256] = {};  // and the inverse
  AxisCache* axis_;  // per plane group (AVX-512 kernels), or null
  int part_ = 0, in_part_ = 0;  // the batch's mesh row, its triangles so far
  // draw16's walker lanes (SpanWalker's state, one triangle a lane) and
  // per-triangle row data.
  alignas(64) int64_t wq_[3][kMaxBatch], wr_[3][kMaxBatch], wd_[3][kMaxBatch], wdq_[3][kMaxBatch], wdr_[3][kMaxBatch];
  alignas(64) int64_t wn_[3][kMaxBatch], wdn_[3][kMaxBatch];
  alignas(64) int64_t lane_lb_[kMaxBatch], lane_hb_[kMaxBatch];
  alignas(64) int32_t span_lo_[kMaxBatch], span_hi_[kMaxBatch], row_k0_[kMaxBatch], row_k1_[kMaxBatch];
  alignas(64) int32_t step_left_[kEvexBatch], step_top_[kEvexBatch];  // by id
  int32_t chunk_k0_[kMaxBatch / 8], chunk_k1_[kMaxBatch / 8];  // rows of a chunk's lanes
  uint8_t lane_hi_[3][kMaxBatch / 8] = {}, lane_lo_[3][kMaxBatch / 8] = {}, lane_flat_[3][kMaxBatch / 8] = {};
  int8_t lane_taps_[kMaxBatch];  // fx.taps | fy.taps << 4 of a vector triangle, 0: drawn directly
  int count_ = 0;
  int64_t covered_ = 0;
};

// Scratch of the row streams for an output `width` px wide: 4 int32
// arrays per plane group, each of plane width + 16 entries (a 16-lane
// group starting at a multiple of 16 stays inside).
std::size_t stream_words(int width) {
  const std::size_t luma = static_cast<std::size_t>(width) + 16, chroma = static_cast<std::size_t>(width + 1) / 2 + 16;
  return 4 * (luma + chroma);
}

// The AVX-512 kernels' index streams: per plane group plane width + 16
// bytes (a 16-byte group load starting at a multiple of 16 stays inside),
// rounded up to 64 bytes, then the table.
std::size_t id_bytes(int plane_width) { return (static_cast<std::size_t>(plane_width) + 16 + 63) / 64 * 64; }
std::size_t index_words(int width) {
  return (id_bytes(width) + id_bytes((width + 1) / 2)) / 4 + kTabCount * kTabStride;
}

// The AxisCaches of the luma and chroma groups.
std::size_t axis_cache_words(Size out, Size source) {
  return axis_words(out.width, source.width) +
         axis_words(Image420::plane_width(out.width, 1), Image420::plane_width(source.width, 1));
}

// The AVX2 row streams, or (AVX-512 kernels) the index streams, the
// source's aprons and the AxisCaches.
std::size_t scratch_words(Size out, Size source, bool evex) {
  return evex ? index_words(out.width) + (apron_bytes(source) + 3) / 4 + axis_cache_words(out, source)
              : stream_words(out.width);
}

void make_index_streams(int32_t* words, int width, IndexStream* streams) {
  uint8_t* bytes = reinterpret_cast<uint8_t*>(words);
  const std::size_t n[2] = {id_bytes(width), id_bytes((width + 1) / 2)};
  int32_t* table = words + (n[0] + n[1]) / 4;
  std::fill_n(table, kTabCount * kTabStride, 0);
  for (int g = 0; g < 2; ++g) {
    streams[g].ids = bytes;
    streams[g].table = table;  // one batch and group is drawn at a time
    std::fill_n(bytes, n[g], kNoTriangle);
    bytes += n[g];
  }
}

void make_streams(int32_t* words, int width, RowStream* streams) {
  const std::size_t n[2] = {static_cast<std::size_t>(width) + 16, static_cast<std::size_t>(width + 1) / 2 + 16};
  int32_t* w = words;
  for (int g = 0; g < 2; ++g) {
    RowStream& s = streams[g];
    s.left = w;
    s.top = w + n[g];
    s.widths = w + 2 * n[g];
    s.recips = w + 3 * n[g];
    std::fill_n(s.widths, n[g], 0);
    w += 4 * n[g];
  }
}

// `scratch`: scratch_words(out size, source size, evex) words for the
// vector path, or null for the portable path.
void render(const Image420& source, Size source_display, const WarpMesh& mesh, Image420& out, RenderStats* stats,
            int32_t* scratch, bool evex) {
  const Size out_stored{out.width(), out.height()};
  const int64_t luma_pixels = int64_t{out_stored.width} * out_stored.height;
  if (stats) stats->uncovered_pixels = luma_pixels;
  if (out.empty() || source.empty() || source_display.width <= 0 || source_display.height <= 0 ||
      !mesh_is_valid(mesh))
    return;  // nothing drawn
  RowStream streams[2];
  IndexStream ids[2];
  if (scratch && evex) make_index_streams(scratch, out.width(), ids);
  else if (scratch) make_streams(scratch, out.width(), streams);

  const Spaces sp = make_spaces(mesh, out_stored, Size{source.width(), source.height()}, source_display);
  uint8_t* apron = scratch && evex ? reinterpret_cast<uint8_t*>(scratch + index_words(out.width())) : nullptr;
  AxisCache axis[2];
  if (scratch && evex) {
    int32_t* w = scratch + index_words(out.width()) + (apron_bytes(Size{source.width(), source.height()}) + 3) / 4;
    make_axis_cache(w, out.width(), source.width(), &axis[0]);
    make_axis_cache(w + axis_words(out.width(), source.width()), out.plane_width(1), source.plane_width(1), &axis[1]);
  }
  Batcher batcher(source, out, scratch && !evex ? streams : nullptr, scratch && evex ? ids : nullptr, apron,
                  scratch && evex ? axis : nullptr);
  // The reference's order (for_each_triangle), a batch per mesh row.
  Triangle t;
  for (int r = 0; r < mesh.rows; ++r) {
    for (int c = 0; c < mesh.cols; ++c) {
      const int v00 = mesh.vertex_index(c, r), v10 = mesh.vertex_index(c + 1, r);
      const int v01 = mesh.vertex_index(c, r + 1), v11 = mesh.vertex_index(c + 1, r + 1);
      if (setup_triangle(mesh, sp, v00, v10, v11, &t)) batcher.add(t);
      if (setup_triangle(mesh, sp, v00, v11, v01, &t)) batcher.add(t);
    }
    batcher.end_mesh_row();
  }
  batcher.flush();  // the last batch (a no-op when empty)
  if (stats) stats->uncovered_pixels = luma_pixels - std::clamp<int64_t>(batcher.covered(), 0, luma_pixels);
}

}  // namespace

void render_mesh(const Image420& source, Size source_display, const WarpMesh& mesh, Image420& out,
                 RenderStats* stats) {
  render_mesh_kernels(source, source_display, mesh, out, stats, render_detail::Kernels::kBest);
}

void render_mesh_portable(const Image420& source, Size source_display, const WarpMesh& mesh, Image420& out,
                          RenderStats* stats) {
  render_mesh_kernels(source, source_display, mesh, out, stats, render_detail::Kernels::kPortable);
}

namespace render_detail {

bool render_mesh_kernels(const Image420& source, Size source_display, const WarpMesh& mesh, Image420& out,
                         RenderStats* stats, Kernels kernels) {
  const bool avx2 = kernels != Kernels::kPortable && cpu_has_avx2();
  const bool evex = kernels == Kernels::kBest && cpu_has_evex();
  if (!avx2 || out.empty()) {
    sr::render(source, source_display, mesh, out, stats, nullptr, false);
  } else {
    std::vector<int32_t> scratch(scratch_words(Size{out.width(), out.height()}, Size{source.width(), source.height()}, evex));
    sr::render(source, source_display, mesh, out, stats, scratch.data(), evex);
  }
  return kernels == Kernels::kPortable || (kernels == Kernels::kAvx2 && avx2) || (kernels == Kernels::kBest);
}

}  // namespace render_detail

Status Renderer::open(Size source_stored, Size output_stored) {
  constexpr int kMaxSide = 16384;
  for (Size s : {source_stored, output_stored})
    if (s.width <= 0 || s.height <= 0 || s.width > kMaxSide || s.height > kMaxSide)
      return invalid_argument("renderer: image size " + std::to_string(s.width) + "x" + std::to_string(s.height) +
                              " outside 1.." + std::to_string(kMaxSide));
  source_stored_ = source_stored;
  output_stored_ = output_stored;
  scratch_.assign(cpu_has_avx2() ? scratch_words(output_stored, source_stored, cpu_has_evex()) : 0, 0);
  open_ = true;
  return Status::ok();
}

Status Renderer::render(const Image420& source, Size source_display, const WarpMesh& mesh, Image420& out,
                        RenderStats* stats) {
  if (!open_) return internal_error("renderer used before open()");
  if (Size{source.width(), source.height()} != source_stored_ || Size{out.width(), out.height()} != output_stored_)
    return invalid_argument("renderer: images do not have the sizes given to open()");
  sr::render(source, source_display, mesh, out, stats, scratch_.empty() ? nullptr : scratch_.data(), cpu_has_evex());
  return Status::ok();
}

}  // namespace sr
