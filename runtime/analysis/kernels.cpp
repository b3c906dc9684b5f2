#include "runtime/analysis/kernels.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>

namespace sr::analysis {

void BoxDownscaler::open(int src_w, int src_h, int dst_w, int dst_h) {
  src_w_ = src_w, src_h_ = src_h, dst_w_ = dst_w, dst_h_ = dst_h;
  x0_.assign(dst_w, 0), x1_.assign(dst_w, 0), y0_.assign(dst_h, 0), y1_.assign(dst_h, 0);
  for (int i = 0; i < dst_w; ++i) {
    x0_[i] = static_cast<int>(static_cast<int64_t>(i) * src_w / dst_w);
    x1_[i] = std::max(x0_[i] + 1, static_cast<int>(static_cast<int64_t>(i + 1) * src_w / dst_w));
    x1_[i] = std::min(x1_[i], src_w);
  }
  for (int j = 0; j < dst_h; ++j) {
    y0_[j] = static_cast<int>(static_cast<int64_t>(j) * src_h / dst_h);
    y1_[j] = std::max(y0_[j] + 1, static_cast<int>(static_cast<int64_t>(j + 1) * src_h / dst_h));
    y1_[j] = std::min(y1_[j], src_h);
  }
  acc_.assign(src_w, 0);
  recip_.assign(dst_w, 0);
  recip_used_ = -1;
  box_w_ = x1_[0] - x0_[0];
  for (int i = 0; i < dst_w; ++i)
    if (x0_[i] != i * box_w_ || x1_[i] - x0_[i] != box_w_) box_w_ = 0;
}

namespace {
// Integer kernels with an AVX2 clone picked at run time (twice the lanes;
// integers, so the same numbers as the baseline clone). The thread
// sanitizer cannot run ifunc resolvers (segmentation.cpp), so TSan builds
// (SR_NO_IFUNC) keep the default clone only.
#ifdef SR_NO_IFUNC
#define SR_KERNEL_CLONES
#else
#define SR_KERNEL_CLONES __attribute__((target_clones("avx2", "default")))
#endif

// Asks for the w bytes at p (a source row of the next box), one cache line
// at a time.
inline void prefetch_row(const uint8_t* p, int w) {
  for (int x = 0; x < w; x += 64) __builtin_prefetch(p + x);
}

// acc = the sum of `rows` source rows, `step` rows apart, from `first`.
// next (not null): the first of next_rows rows, next_step apart, that the
// next call reads; row k of them is asked for before row k here is summed.
// The source is a full-resolution plane read once, far larger than the
// caches, and the rows read are not adjacent (every stride-th row): the
// hardware prefetcher stops at each row's end (and at each 4 kB page), so
// each row would start with a full memory latency. Asking one box ahead
// hides it. (Prefetches change no value.)
SR_KERNEL_CLONES void sum_rows(const uint8_t* first, std::ptrdiff_t step, int rows, int w, const uint8_t* next,
                               std::ptrdiff_t next_step, int next_rows, uint16_t* __restrict acc) {
  if (next && next_rows > 0) prefetch_row(next, w);
  for (int x = 0; x < w; ++x) acc[x] = first[x];
  for (int k = 1; k < rows; ++k) {
    if (next && k < next_rows) prefetch_row(next + k * next_step, w);
    const uint8_t* r = first + k * step;
    for (int x = 0; x < w; ++x) acc[x] = static_cast<uint16_t>(acc[x] + r[x]);
  }
  if (next)
    for (int k = rows; k < next_rows; ++k) prefetch_row(next + k * next_step, w);
}

// Boxes of K columns tiling the row from column 0, each rounded-divided as
// (sum + add) * m >> shift (m and shift checked exact at open-time for every
// possible sum, BoxDownscaler::run).
template <int K>
__attribute__((always_inline)) inline void box_divide_k(const uint16_t* __restrict acc, int count, uint32_t add,
                                                        uint32_t m, int shift, uint8_t* __restrict out) {
  for (int i = 0; i < count; ++i) {
    uint32_t s = add;
    for (int k = 0; k < K; ++k) s += acc[i * K + k];
    out[i] = static_cast<uint8_t>((s * m) >> shift);
  }
}

// false: no loop for this width (the caller takes the general path).
SR_KERNEL_CLONES bool box_divide(const uint16_t* acc, int count, int box_w, uint32_t add, uint32_t m, int shift,
                                 uint8_t* out) {
  switch (box_w) {
    case 1: box_divide_k<1>(acc, count, add, m, shift, out); return true;
    case 2: box_divide_k<2>(acc, count, add, m, shift, out); return true;
    case 3: box_divide_k<3>(acc, count, add, m, shift, out); return true;
    case 4: box_divide_k<4>(acc, count, add, m, shift, out); return true;
    case 5: box_divide_k<5>(acc, count, add, m, shift, out); return true;
    case 6: box_divide_k<6>(acc, count, add, m, shift, out); return true;
    case 8: box_divide_k<8>(acc, count, add, m, shift, out); return true;
    default: return false;
  }
}

// A 32-bit reciprocal for dividing every num in [0, num_max] by nn:
// (num * m) >> shift == num / nn, checked for each num (so exact by
// construction), with num_max * m < 2^32. false: none found.
bool exact_reciprocal32(uint32_t nn, uint32_t num_max, uint32_t* m_out, int* shift_out) {
  for (int shift = 0; shift < 32; ++shift) {
    const uint64_t m = ((uint64_t{1} << shift) + nn - 1) / nn;
    if (static_cast<uint64_t>(num_max) * m >= (uint64_t{1} << 32)) return false;
    bool ok = true;
    for (uint32_t num = 0; num <= num_max && ok; ++num) ok = ((num * m) >> shift) == num / nn;
    if (ok) {
      *m_out = static_cast<uint32_t>(m), *shift_out = shift;
      return true;
    }
  }
  return false;
}
}  // namespace

void BoxDownscaler::run(const uint8_t* src, int src_stride, Plane8* dst) {
  uint16_t* acc = acc_.data();
  for (int j = 0; j < dst_h_; ++j) {
    const int rows = y1_[j] - y0_[j];
    const int stride = std::max(1, rows / 3);
    const uint8_t* r0 = src + static_cast<std::ptrdiff_t>(y0_[j]) * src_stride;
    const int used = (rows - 1) / stride + 1;  // rows y0, y0 + stride, ... below y1
    const uint8_t* next = nullptr;
    std::ptrdiff_t next_step = 0;
    int next_used = 0;
    if (j + 1 < dst_h_) {
      const int nrows = y1_[j + 1] - y0_[j + 1], nstride = std::max(1, nrows / 3);
      next = src + static_cast<std::ptrdiff_t>(y0_[j + 1]) * src_stride;
      next_step = static_cast<std::ptrdiff_t>(nstride) * src_stride;
      next_used = (nrows - 1) / nstride + 1;
    }
    sum_rows(r0, static_cast<std::ptrdiff_t>(stride) * src_stride, used, src_w_, next, next_step, next_used, acc);
    // (s + n/2) / n by a multiply: a 32-bit reciprocal for uniform boxes
    // (found once per number of rows), else ceil(2^40 / n) per column,
    // exact while (s + n/2) * n < 2^40 (the error of the reciprocal stays
    // below 1/n), which holds for n < 2^16 as s <= 255 n. Larger boxes divide.
    if (used != recip_used_) {
      for (int i = 0; i < dst_w_; ++i) {
        const uint64_t nn = static_cast<uint64_t>(used) * static_cast<uint64_t>(x1_[i] - x0_[i]);
        recip_[i] = nn < (1u << 16) ? ((uint64_t{1} << 40) + nn - 1) / nn : 0;
      }
      uniform_ok_ = false;
      if (box_w_ > 0 && static_cast<uint64_t>(used) * box_w_ < (1u << 16)) {
        const uint32_t nn = static_cast<uint32_t>(used * box_w_);
        uniform_ok_ = exact_reciprocal32(nn, 255 * nn + nn / 2, &recip32_, &shift32_);
      }
      recip_used_ = used;
    }
    uint8_t* out = dst->row(j);
    if (uniform_ok_ &&
        box_divide(acc, dst_w_, box_w_, static_cast<uint32_t>(used * box_w_) / 2, recip32_, shift32_, out))
      continue;
    for (int i = 0; i < dst_w_; ++i) {
      uint32_t s = 0;
      for (int x = x0_[i]; x < x1_[i]; ++x) s += acc[x];
      const uint32_t nn = static_cast<uint32_t>(used) * static_cast<uint32_t>(x1_[i] - x0_[i]);
      const uint64_t num = s + nn / 2;
      out[i] = static_cast<uint8_t>(recip_[i] != 0 ? (num * recip_[i]) >> 40 : num / nn);
    }
  }
}

void BoxDownscaler::run_reference(const uint8_t* src, int src_stride, Plane8* dst) {
  uint16_t* acc = acc_.data();
  for (int j = 0; j < dst_h_; ++j) {
    // Tall boxes are sampled every stride-th row (at most 5 rows per box,
    // plenty for a saliency-scale picture; halves the reads at 1080p).
    const int rows = y1_[j] - y0_[j];
    const int stride = std::max(1, rows / 3);
    const uint8_t* r0 = src + static_cast<std::ptrdiff_t>(y0_[j]) * src_stride;
    for (int x = 0; x < src_w_; ++x) acc[x] = r0[x];
    int used = 1;
    for (int y = y0_[j] + stride; y < y1_[j]; y += stride, ++used) {
      const uint8_t* r = src + static_cast<std::ptrdiff_t>(y) * src_stride;
      for (int x = 0; x < src_w_; ++x) acc[x] = static_cast<uint16_t>(acc[x] + r[x]);
    }
    uint8_t* out = dst->row(j);
    for (int i = 0; i < dst_w_; ++i) {
      uint32_t s = 0;
      for (int x = x0_[i]; x < x1_[i]; ++x) s += acc[x];
      const uint32_t n = static_cast<uint32_t>(used) * static_cast<uint32_t>(x1_[i] - x0_[i]);
      out[i] = static_cast<uint8_t>((s + n / 2) / n);
    }
  }
}

void blur121(const Plane8& in, Plane8* tmp, Plane8* out) {
  const int w = in.width, h = in.height;
  for (int y = 0; y < h; ++y) {
    const uint8_t* a = in.row(std::max(0, y - 1));
    const uint8_t* b = in.row(y);
    const uint8_t* c = in.row(std::min(h - 1, y + 1));
    uint8_t* t = tmp->row(y);
    for (int x = 0; x < w; ++x) t[x] = static_cast<uint8_t>((a[x] + 2 * b[x] + c[x] + 2) >> 2);
  }
  for (int y = 0; y < h; ++y) {
    const uint8_t* t = tmp->row(y);
    uint8_t* o = out->row(y);
    o[0] = static_cast<uint8_t>((3 * t[0] + t[std::min(1, w - 1)] + 2) >> 2);
    for (int x = 1; x < w - 1; ++x) o[x] = static_cast<uint8_t>((t[x - 1] + 2 * t[x] + t[x + 1] + 2) >> 2);
    if (w > 1) o[w - 1] = static_cast<uint8_t>((t[w - 2] + 3 * t[w - 1] + 2) >> 2);
  }
}

void half_size(const Plane8& in, Plane8* out) {
  const int w = in.width, h = in.height;
  for (int j = 0; j < out->height; ++j) {
    const uint8_t* a = in.row(std::min(h - 1, 2 * j));
    const uint8_t* b = in.row(std::min(h - 1, 2 * j + 1));
    uint8_t* o = out->row(j);
    for (int i = 0; i < out->width; ++i) {
      const int x0 = std::min(w - 1, 2 * i), x1 = std::min(w - 1, 2 * i + 1);
      o[i] = static_cast<uint8_t>((a[x0] + a[x1] + b[x0] + b[x1] + 2) >> 2);
    }
  }
}

namespace {
// The vertical pass of box_mean: a sum over the clamped window, divided by
// its length (multiplied by the reciprocal), in the row order of the plain
// version.
void box_mean_vertical(const PlaneF& in, int r, PlaneF* tmp) {
  const int w = in.width, h = in.height;
  for (int y = 0; y < h; ++y) {
    const int y0 = std::max(0, y - r), y1 = std::min(h - 1, y + r);
    const float inv = 1.0f / static_cast<float>(y1 - y0 + 1);
    float* t = tmp->row(y);
    for (int x = 0; x < w; ++x) t[x] = 0;
    for (int yy = y0; yy <= y1; ++yy) {
      const float* s = in.row(yy);
      for (int x = 0; x < w; ++x) t[x] += s[x];
    }
    for (int x = 0; x < w; ++x) t[x] *= inv;
  }
}

// Interior columns [R, w - R) of the horizontal pass: the same additions in
// the same order (from 0, left to right: 0 + v is not always v, -0.0), the
// same division, as a fixed-length loop that vectorises across x.
template <int R>
void box_mean_interior(const float* t, int w, float* o) {
  constexpr float kLen = 2 * R + 1;
  for (int x = R; x < w - R; ++x) {
    float s = 0;
    for (int k = -R; k <= R; ++k) s += t[x + k];
    o[x] = s / kLen;
  }
}
}  // namespace

void box_mean(const PlaneF& in, int r, PlaneF* tmp, PlaneF* out) {
  const int w = in.width, h = in.height;
  box_mean_vertical(in, r, tmp);
  for (int y = 0; y < h; ++y) {
    const float* t = tmp->row(y);
    float* o = out->row(y);
    auto edge = [&](int x) {
      const int x0 = std::max(0, x - r), x1 = std::min(w - 1, x + r);
      float s = 0;
      for (int xx = x0; xx <= x1; ++xx) s += t[xx];
      o[x] = s / static_cast<float>(x1 - x0 + 1);
    };
    if ((r == 1 || r == 2) && w > 2 * r) {
      for (int x = 0; x < r; ++x) edge(x);
      if (r == 1) box_mean_interior<1>(t, w, o);
      else box_mean_interior<2>(t, w, o);
      for (int x = w - r; x < w; ++x) edge(x);
    } else {
      for (int x = 0; x < w; ++x) edge(x);
    }
  }
}

namespace {
// Rounds half away from zero, as llround does, without the libm call (a
// third of the kernel's time).
int64_t to_fixed(float v) {
  const double scaled = static_cast<double>(v) * (1 << kWideBoxFraction);
  return static_cast<int64_t>(scaled + (scaled >= 0 ? 0.5 : -0.5));
}
float from_fixed_mean(int64_t sum, int count) {
  return static_cast<float>(static_cast<double>(sum) / (static_cast<double>(count) * (1 << kWideBoxFraction)));
}
}  // namespace

void wide_box_mean(const PlaneF& in, int r, int64_t* sat, PlaneF* out) {
  const int w = in.width, h = in.height, sw = w + 1;
  std::fill(sat, sat + sw, int64_t{0});
  for (int y = 0; y < h; ++y) {
    const float* row = in.row(y);
    int64_t* above = sat + static_cast<std::size_t>(y) * sw;
    int64_t* cur = above + sw;
    cur[0] = 0;
    int64_t run = 0;
    for (int x = 0; x < w; ++x) {
      run += to_fixed(row[x]);
      cur[x + 1] = above[x + 1] + run;
    }
  }
  for (int y = 0; y < h; ++y) {
    const int y0 = std::max(0, y - r), y1 = std::min(h - 1, y + r) + 1;
    const int64_t* top = sat + static_cast<std::size_t>(y0) * sw;
    const int64_t* bottom = sat + static_cast<std::size_t>(y1) * sw;
    float* o = out->row(y);
    for (int x = 0; x < w; ++x) {
      const int x0 = std::max(0, x - r), x1 = std::min(w - 1, x + r) + 1;
      const int64_t sum = bottom[x1] - bottom[x0] - top[x1] + top[x0];
      o[x] = from_fixed_mean(sum, (x1 - x0) * (y1 - y0));
    }
  }
}

void wide_box_mean_reference(const PlaneF& in, int r, PlaneF* out) {
  const int w = in.width, h = in.height;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int y0 = std::max(0, y - r), y1 = std::min(h - 1, y + r);
      const int x0 = std::max(0, x - r), x1 = std::min(w - 1, x + r);
      int64_t sum = 0;
      for (int yy = y0; yy <= y1; ++yy)
        for (int xx = x0; xx <= x1; ++xx) sum += to_fixed(in.row(yy)[xx]);
      out->row(y)[x] = from_fixed_mean(sum, (x1 - x0 + 1) * (y1 - y0 + 1));
    }
}

void box_mean_reference(const PlaneF& in, int r, PlaneF* tmp, PlaneF* out) {
  const int w = in.width, h = in.height;
  // Vertical then horizontal, each a sum over the clamped window divided by
  // its length; a direct sum (not a running one) so rounding never drifts
  // along the row. Windows are small (r <= 4).
  for (int y = 0; y < h; ++y) {
    const int y0 = std::max(0, y - r), y1 = std::min(h - 1, y + r);
    const float inv = 1.0f / static_cast<float>(y1 - y0 + 1);
    float* t = tmp->row(y);
    for (int x = 0; x < w; ++x) t[x] = 0;
    for (int yy = y0; yy <= y1; ++yy) {
      const float* s = in.row(yy);
      for (int x = 0; x < w; ++x) t[x] += s[x];
    }
    for (int x = 0; x < w; ++x) t[x] *= inv;
  }
  for (int y = 0; y < h; ++y) {
    const float* t = tmp->row(y);
    float* o = out->row(y);
    for (int x = 0; x < w; ++x) {
      const int x0 = std::max(0, x - r), x1 = std::min(w - 1, x + r);
      float s = 0;
      for (int xx = x0; xx <= x1; ++xx) s += t[xx];
      o[x] = s / static_cast<float>(x1 - x0 + 1);
    }
  }
}

namespace {
inline int quantile_bin(float v) { return std::clamp(static_cast<int>(v * kQuantileBins), 0, kQuantileBins - 1); }

// The cumulative search shared by the histogram quantiles: the upper edge of
// the first bin whose running count reaches q * total (integer counts, exact
// in double).
void quantiles_of_histogram(const uint32_t* h, int total, const double* q, int nq, float* out) {
  for (int k = 0; k < nq; ++k) {
    const double target = q[k] * total;
    double acc = 0;
    out[k] = 1.0f;
    for (int b = 0; b < kQuantileBins; ++b) {
      acc += h[b];
      if (acc >= target) {
        out[k] = static_cast<float>(b + 1) / kQuantileBins;
        break;
      }
    }
  }
}

}  // namespace

void histogram_quantiles(const float* values, int count, const double* q, int nq, uint32_t* h, float* out) {
  std::fill(h, h + 4 * kQuantileBins, 0u);
  // The bins of a block of values first (a loop that vectorises: the same
  // quantile_bin per value), then the four interleaved increments.
  constexpr int kBlock = 256;
  int32_t bins[kBlock];
  int i = 0;
  for (; i + kBlock <= count; i += kBlock) {
    for (int k = 0; k < kBlock; ++k) bins[k] = quantile_bin(values[i + k]);
    for (int k = 0; k < kBlock; k += 4)
      ++h[bins[k]], ++h[kQuantileBins + bins[k + 1]], ++h[2 * kQuantileBins + bins[k + 2]], ++h[3 * kQuantileBins + bins[k + 3]];
  }
  for (; i + 4 <= count; i += 4) {
    ++h[quantile_bin(values[i])], ++h[kQuantileBins + quantile_bin(values[i + 1])];
    ++h[2 * kQuantileBins + quantile_bin(values[i + 2])], ++h[3 * kQuantileBins + quantile_bin(values[i + 3])];
  }
  for (; i < count; ++i) ++h[quantile_bin(values[i])];
  for (int b = 0; b < kQuantileBins; ++b)
    h[b] += h[kQuantileBins + b] + h[2 * kQuantileBins + b] + h[3 * kQuantileBins + b];
  quantiles_of_histogram(h, count, q, nq, out);
}

void weighted_histogram_quantiles(const float* values, const uint32_t* weights, int count, int total, const double* q,
                                  int nq, uint32_t* h, float* out) {
  std::fill(h, h + kQuantileBins, 0u);
  for (int i = 0; i < count; ++i) h[quantile_bin(values[i])] += weights[i];
  quantiles_of_histogram(h, total, q, nq, out);
}

float histogram_quantile_reference(const float* values, int count, double q) {
  std::vector<uint32_t> hist(kQuantileBins, 0u);  // test only: allocates
  for (int i = 0; i < count; ++i) ++hist[quantile_bin(values[i])];
  const double target = q * count;
  double acc = 0;
  for (int b = 0; b < kQuantileBins; ++b) {
    acc += hist[b];
    if (acc >= target) return static_cast<float>(b + 1) / kQuantileBins;
  }
  return 1.0f;
}

void upscale_bilinear(const PlaneF& in, float scale, PlaneF* out) {
  const float fx = static_cast<float>(in.width) / static_cast<float>(out->width);
  const float fy = static_cast<float>(in.height) / static_cast<float>(out->height);
  for (int y = 0; y < out->height; ++y) {
    float sy = (static_cast<float>(y) + 0.5f) * fy - 0.5f;
    sy = std::clamp(sy, 0.0f, static_cast<float>(in.height - 1));
    const int y0 = std::min(static_cast<int>(sy), in.height - 1), y1 = std::min(y0 + 1, in.height - 1);
    const float ty = sy - static_cast<float>(y0);
    const float* a = in.row(y0);
    const float* b = in.row(y1);
    float* o = out->row(y);
    for (int x = 0; x < out->width; ++x) {
      float sx = (static_cast<float>(x) + 0.5f) * fx - 0.5f;
      sx = std::clamp(sx, 0.0f, static_cast<float>(in.width - 1));
      const int x0 = std::min(static_cast<int>(sx), in.width - 1), x1 = std::min(x0 + 1, in.width - 1);
      const float tx = sx - static_cast<float>(x0);
      const float top = a[x0] + (a[x1] - a[x0]) * tx;
      const float bottom = b[x0] + (b[x1] - b[x0]) * tx;
      o[x] = (top + (bottom - top) * ty) * scale;
    }
  }
}

void BilinearUpscaler::open(int in_w, int in_h, int out_w, int out_h) {
  x0_.assign(out_w, 0), x1_.assign(out_w, 0), tx_.assign(out_w, 0.0f);
  y0_.assign(out_h, 0), y1_.assign(out_h, 0), ty_.assign(out_h, 0.0f);
  const float fx = static_cast<float>(in_w) / static_cast<float>(out_w);
  const float fy = static_cast<float>(in_h) / static_cast<float>(out_h);
  for (int y = 0; y < out_h; ++y) {
    float sy = (static_cast<float>(y) + 0.5f) * fy - 0.5f;
    sy = std::clamp(sy, 0.0f, static_cast<float>(in_h - 1));
    y0_[y] = std::min(static_cast<int>(sy), in_h - 1), y1_[y] = std::min(y0_[y] + 1, in_h - 1);
    ty_[y] = sy - static_cast<float>(y0_[y]);
  }
  for (int x = 0; x < out_w; ++x) {
    float sx = (static_cast<float>(x) + 0.5f) * fx - 0.5f;
    sx = std::clamp(sx, 0.0f, static_cast<float>(in_w - 1));
    x0_[x] = std::min(static_cast<int>(sx), in_w - 1), x1_[x] = std::min(x0_[x] + 1, in_w - 1);
    tx_[x] = sx - static_cast<float>(x0_[x]);
  }
  // Twice the width (the coarse -> analysis case): check that the tables
  // are the regular pattern run() then assumes, bit for bit.
  twice_ = out_w == 2 * in_w && in_w >= 2;
  if (twice_) {
    std::memcpy(&tx_odd_, &tx_[1], sizeof(float)), std::memcpy(&tx_even_, &tx_[2], sizeof(float));
    for (int k = 0; k + 1 < in_w && twice_; ++k)
      for (int x : {2 * k + 1, 2 * k + 2})
        twice_ = twice_ && x0_[x] == k && x1_[x] == k + 1 &&
                 std::memcmp(&tx_[x], x % 2 ? &tx_odd_ : &tx_even_, sizeof(float)) == 0;
  }
}

void BilinearUpscaler::run(const PlaneF& in, float scale, PlaneF* out) const {
  const int w = static_cast<int>(x0_.size()), h = static_cast<int>(y0_.size());
  const int32_t* x0 = x0_.data();
  const int32_t* x1 = x1_.data();
  const float* tx = tx_.data();
  for (int y = 0; y < h; ++y) {
    const float* a = in.row(y0_[y]);
    const float* b = in.row(y1_[y]);
    const float ty = ty_[y];
    float* o = out->row(y);
    if (twice_) {
      // Columns 2k + 1 and 2k + 2 both sit between input columns k and
      // k + 1 (weights tx_odd_, tx_even_): contiguous loads instead of
      // gathers, the same expressions.
      const int in_w = w / 2;
      for (int k = 0; k + 1 < in_w; ++k) {
        const float a0 = a[k], a1 = a[k + 1], b0 = b[k], b1 = b[k + 1];
        const float top_o = a0 + (a1 - a0) * tx_odd_, bottom_o = b0 + (b1 - b0) * tx_odd_;
        const float top_e = a0 + (a1 - a0) * tx_even_, bottom_e = b0 + (b1 - b0) * tx_even_;
        o[2 * k + 1] = (top_o + (bottom_o - top_o) * ty) * scale;
        o[2 * k + 2] = (top_e + (bottom_e - top_e) * ty) * scale;
      }
      for (int x : {0, w - 1}) {
        const float top = a[x0[x]] + (a[x1[x]] - a[x0[x]]) * tx[x];
        const float bottom = b[x0[x]] + (b[x1[x]] - b[x0[x]]) * tx[x];
        o[x] = (top + (bottom - top) * ty) * scale;
      }
      continue;
    }
    for (int x = 0; x < w; ++x) {
      const float top = a[x0[x]] + (a[x1[x]] - a[x0[x]]) * tx[x];
      const float bottom = b[x0[x]] + (b[x1[x]] - b[x0[x]]) * tx[x];
      o[x] = (top + (bottom - top) * ty) * scale;
    }
  }
}

// ---------------------------------------------------------------------------

void GlobalMotion::open(int coarse_w, int coarse_h, int range_quarter_px) {
  range_ = range_quarter_px;
  qcur_.allocate((coarse_w + 1) / 2, (coarse_h + 1) / 2);
  qprev_.allocate((coarse_w + 1) / 2, (coarse_h + 1) / 2);
}

namespace {

// Mean absolute difference of cur(p) and prev(p - (dx, dy)) over the inner
// window [m, w - m) x [m, h - m), the same pixels for every shift <= m.
double shifted_mad(const Plane8& cur, const Plane8& prev, int dx, int dy, int m) {
  const int w = cur.width, h = cur.height;
  uint64_t s = 0;
  for (int y = m; y < h - m; ++y) {
    const uint8_t* c = cur.row(y);
    const uint8_t* p = prev.row(y - dy) - dx;
    uint32_t rs = 0;
    for (int x = m; x < w - m; ++x) rs += static_cast<uint32_t>(std::abs(c[x] - p[x]));
    s += rs;
  }
  const int64_t n = static_cast<int64_t>(std::max(1, w - 2 * m)) * std::max(1, h - 2 * m);
  return static_cast<double>(s) / static_cast<double>(n);
}

double parabola_offset(double cm, double c0, double cp) {
  const double den = cm - 2 * c0 + cp;
  if (!(den > 0)) return 0;
  return std::clamp(0.5 * (cm - cp) / den, -0.5, 0.5);
}

}  // namespace

void GlobalMotion::estimate(const Plane8& cur, const Plane8& prev, float* gx, float* gy) {
  half_size(cur, &qcur_);
  half_size(prev, &qprev_);
  const int r = std::max(0, std::min(range_, std::min(qcur_.width, qcur_.height) / 4));
  int bx = 0, by = 0;
  double best = std::numeric_limits<double>::infinity();
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      // A slight preference for small shifts breaks ties on flat content.
      const double c = shifted_mad(qcur_, qprev_, dx, dy, r) * (1.0 + 0.002 * (std::abs(dx) + std::abs(dy)));
      if (c < best) best = c, bx = dx, by = dy;
    }
  // Refine at coarse size: +-1 around twice the quarter-size shift.
  const int m = 2 * r + 2;
  int cx = 2 * bx, cy = 2 * by;
  double c3[3][3];
  double cbest = std::numeric_limits<double>::infinity();
  int rx = 0, ry = 0;
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) {
      c3[dy + 1][dx + 1] = shifted_mad(cur, prev, cx + dx, cy + dy, m);
      if (c3[dy + 1][dx + 1] < cbest) cbest = c3[dy + 1][dx + 1], rx = dx, ry = dy;
    }
  cx += rx, cy += ry;
  // Sub-pixel from the costs around the refined minimum (recomputed when the
  // minimum moved to the edge of the 3x3 block).
  const double c0 = shifted_mad(cur, prev, cx, cy, m + 1);
  const double cxm = shifted_mad(cur, prev, cx - 1, cy, m + 1), cxp = shifted_mad(cur, prev, cx + 1, cy, m + 1);
  const double cym = shifted_mad(cur, prev, cx, cy - 1, m + 1), cyp = shifted_mad(cur, prev, cx, cy + 1, m + 1);
  *gx = static_cast<float>(cx + parabola_offset(cxm, c0, cxp));
  *gy = static_cast<float>(cy + parabola_offset(cym, c0, cyp));
}

// ---------------------------------------------------------------------------

void DisparityMatcher::open(int w, int h, int range, int radius) {
  range_ = range, radius_ = radius;
  diff_.allocate(w, h);
  vsum_.allocate(w, h);
  vrows_.allocate(w, 2 * range + 1);
  bd_row_.assign(w, 0);
  cost_.allocate(w, h), prev_cost_.allocate(w, h), best_.allocate(w, h);
  c_minus_.allocate(w, h), c_plus_.allocate(w, h), sum_.allocate(w, h);
  best_d_.allocate(w, h);
}

// The costs of run_reference, in integers (exact in any order), computed
// with running sums: the vertical window sum of a row is the previous row's
// plus the entering row minus the leaving one; the horizontal one is a
// fixed 7-tap sum in the interior (the clamped, rescaled windows at the
// ends as before); the winner update is branch-free so it vectorises.
// Row by row, all candidates of a row at once: the running vertical sums
// of every candidate (one row each, vrows_), the cost rows of this and the
// previous candidate and the winner state of the row stay in L1. (Looping
// over candidates outside, as run_reference does, streams seven
// full-frame planes through the cache once per candidate.) Each pixel
// still sees its candidates in increasing d with the same costs, so the
// winner, its neighbours and the sums are the same.
namespace {
// |left(x) - right(x - d)| of one row (the right row clamped at its ends),
// added to (add) or subtracted from v. (A function of its own, with
// __restrict parameters, so it vectorises without alias checks.)
SR_KERNEL_CLONES void accumulate_diff(const uint8_t* __restrict l, const uint8_t* __restrict rr, int w, int d, bool add,
                                      uint32_t* __restrict v) {
  const int xa = std::clamp(d, 0, w), xb = std::clamp(w + d, 0, w);
  if (add) {
    for (int x = 0; x < xa; ++x) v[x] += static_cast<uint32_t>(std::abs(l[x] - rr[0]));
    for (int x = xa; x < xb; ++x) v[x] += static_cast<uint32_t>(std::abs(l[x] - rr[x - d]));
    for (int x = xb; x < w; ++x) v[x] += static_cast<uint32_t>(std::abs(l[x] - rr[w - 1]));
  } else {
    for (int x = 0; x < xa; ++x) v[x] -= static_cast<uint32_t>(std::abs(l[x] - rr[0]));
    for (int x = xa; x < xb; ++x) v[x] -= static_cast<uint32_t>(std::abs(l[x] - rr[x - d]));
    for (int x = xb; x < w; ++x) v[x] -= static_cast<uint32_t>(std::abs(l[x] - rr[w - 1]));
  }
}

// The window costs of one row from its vertical sums v (rows: the rows in
// the vertical window): a fixed 7-tap sum in the interior, the clamped
// windows rescaled to the full area at the ends, as run_reference.
SR_KERNEL_CLONES void cost_row(const uint32_t* __restrict v, int w, int r, uint32_t rows, uint32_t* __restrict c) {
  const uint32_t full = static_cast<uint32_t>(2 * r + 1);
  auto edge = [&](int x) {
    const int x0 = std::max(0, x - r), x1 = std::min(w - 1, x + r);
    uint32_t run = 0;
    for (int xx = x0; xx <= x1; ++xx) run += v[xx];
    const uint32_t cols = static_cast<uint32_t>(x1 - x0 + 1);
    c[x] = (rows == full && cols == full) ? run : run * (full * full) / (rows * cols);
  };
  const int lo = std::min(r, w), hi = std::max(lo, w - r);
  for (int x = 0; x < lo; ++x) edge(x);
  if (rows == full && r == 3) {
    for (int x = lo; x < hi; ++x) c[x] = v[x - 3] + v[x - 2] + v[x - 1] + v[x] + v[x + 1] + v[x + 2] + v[x + 3];
  } else {
    for (int x = lo; x < hi; ++x) edge(x);
  }
  for (int x = hi; x < w; ++x) edge(x);
}

// The winner update of one row for candidate d (costs c; pc: the previous
// candidate's): the branch-free form of run_reference's update. Every load
// unconditional and the first candidate's "no previous cost" as an OR with
// all ones (kInf), so the loop is selects only and vectorises (a function of
// its own: __restrict is only honoured on parameters, and with seven arrays
// the alias checks would exceed GCC's limit).
SR_KERNEL_CLONES void winner_row(const uint32_t* __restrict c, const uint32_t* __restrict pc, int w, int32_t d,
                                 bool first, uint32_t* __restrict sum, uint32_t* __restrict cm,
                                 uint32_t* __restrict cp, uint32_t* __restrict best, int32_t* __restrict bd) {
  constexpr uint32_t kInf = std::numeric_limits<uint32_t>::max();
  const uint32_t first_mask = first ? kInf : 0u;
  const int32_t dm1 = d - 1;
  for (int x = 0; x < w; ++x) {
    const uint32_t ci = c[x], b = best[x], m = cm[x], p = cp[x], pv = pc[x] | first_mask;
    const int32_t bx = bd[x];
    sum[x] += ci;
    const bool lt = ci < b;
    cm[x] = lt ? pv : m;
    cp[x] = lt ? kInf : (bx == dm1 ? ci : p);
    best[x] = lt ? ci : b;
    bd[x] = lt ? d : bx;
  }
}

// The candidate loop of DisparityMatcher::run (integers only, so the AVX2
// clone gives the same numbers as the baseline one; the baseline x86-64
// has no 32-bit unsigned compare, min or absolute value in vectors).
// vr: (2 range + 1) rows of w, the running vertical sums per candidate;
// cur, prev, bd_row: a row each.
SR_KERNEL_CLONES void match_rows(const Plane8& left, const Plane8& right, int range, int r, uint32_t* __restrict vr,
                                 uint32_t* cur, uint32_t* prev, Plane<uint32_t>* best_p, Plane<uint32_t>* sum_p,
                                 Plane<uint32_t>* cm_p, Plane<uint32_t>* cp_p, Plane<int16_t>* bd_p,
                                 int32_t* __restrict bd_row) {
  const int w = left.width, h = left.height;
  constexpr uint32_t kInf = std::numeric_limits<uint32_t>::max();
  const int nd = 2 * range + 1;
  for (int i = 0; i < nd * w; ++i) vr[i] = 0;
  for (int k = 0; k < nd; ++k)
    for (int yy = 0; yy < std::min(r, h); ++yy)  // rows [0, r): row y + r enters at y
      accumulate_diff(left.row(yy), right.row(yy), w, k - range, true, vr + k * w);
  for (int y = 0; y < h; ++y) {
    const int y0 = std::max(0, y - r), y1 = std::min(h - 1, y + r);
    const uint32_t rows = static_cast<uint32_t>(y1 - y0 + 1);
    uint32_t* __restrict best = best_p->row(y);
    uint32_t* __restrict sum = sum_p->row(y);
    uint32_t* __restrict cm = cm_p->row(y);
    uint32_t* __restrict cp = cp_p->row(y);
    int32_t* __restrict bd = bd_row;  // 32-bit like the costs, so the update is one vector width
    for (int x = 0; x < w; ++x) best[x] = kInf, sum[x] = 0, cp[x] = kInf, cm[x] = kInf, bd[x] = 0;
    for (int k = 0; k < nd; ++k) {
      const int d = k - range;
      uint32_t* __restrict v = vr + k * w;  // rows [max(0, y - r), min(h - 1, y + r)] of candidate d
      if (y + r < h) accumulate_diff(left.row(y + r), right.row(y + r), w, d, true, v);
      if (y - r - 1 >= 0) accumulate_diff(left.row(y - r - 1), right.row(y - r - 1), w, d, false, v);
      uint32_t* c = cur;
      cost_row(v, w, r, rows, c);
      winner_row(c, prev, w, d, k == 0, sum, cm, cp, best, bd);
      std::swap(cur, prev);
    }
    int16_t* __restrict bd16 = bd_p->row(y);
    for (int x = 0; x < w; ++x) bd16[x] = static_cast<int16_t>(bd[x]);
  }
}
}  // namespace

void DisparityMatcher::run(const Plane8& left, const Plane8& right, PlaneF* disparity, PlaneF* confidence) {
  const int w = left.width, h = left.height, r = radius_;
  constexpr uint32_t kInf = std::numeric_limits<uint32_t>::max();
  const int count = w * h;
  match_rows(left, right, range_, r, vrows_.px.data(), cost_.px.data(), prev_cost_.px.data(), &best_, &sum_, &c_minus_,
             &c_plus_, &best_d_, bd_row_.data());
  const double candidates = 2.0 * range_ + 1.0;
  const double floor = 4.0 * (2 * r + 1) * (2 * r + 1);
  for (int i = 0; i < count; ++i) {
    const double b = best_.px[i];
    double off = 0;
    if (c_minus_.px[i] != kInf && c_plus_.px[i] != kInf) off = parabola_offset(c_minus_.px[i], b, c_plus_.px[i]);
    disparity->px[i] = static_cast<float>(best_d_.px[i] + off);
    const double mean = static_cast<double>(sum_.px[i]) / candidates;
    confidence->px[i] = static_cast<float>(std::clamp((mean - b) / std::max(mean, floor), 0.0, 1.0));
  }
}

void DisparityMatcher::run_reference(const Plane8& left, const Plane8& right, PlaneF* disparity, PlaneF* confidence) {
  const int w = left.width, h = left.height, r = radius_;
  constexpr uint32_t kInf = std::numeric_limits<uint32_t>::max();
  std::fill(best_.px.begin(), best_.px.end(), kInf);
  std::fill(sum_.px.begin(), sum_.px.end(), 0u);
  std::fill(c_plus_.px.begin(), c_plus_.px.end(), kInf);
  std::fill(c_minus_.px.begin(), c_minus_.px.end(), kInf);
  std::fill(best_d_.px.begin(), best_d_.px.end(), static_cast<int16_t>(0));
  for (int d = -range_; d <= range_; ++d) {
    // Absolute differences left(x) - right(x - d), the right row clamped at
    // its ends (replicated edge pixels: flat content stays flat).
    for (int y = 0; y < h; ++y) {
      const uint8_t* l = left.row(y);
      const uint8_t* rr = right.row(y);
      uint16_t* o = diff_.row(y);
      const int xa = std::clamp(d, 0, w), xb = std::clamp(w + d, 0, w);
      for (int x = 0; x < xa; ++x) o[x] = static_cast<uint16_t>(std::abs(l[x] - rr[0]));
      for (int x = xa; x < xb; ++x) o[x] = static_cast<uint16_t>(std::abs(l[x] - rr[x - d]));
      for (int x = xb; x < w; ++x) o[x] = static_cast<uint16_t>(std::abs(l[x] - rr[w - 1]));
    }
    // Window sums: vertical, then horizontal (clamped windows at the edges,
    // scaled to the full window area so costs stay comparable).
    for (int y = 0; y < h; ++y) {
      uint32_t* v = vsum_.row(y);
      for (int x = 0; x < w; ++x) v[x] = 0;
      const int y0 = std::max(0, y - r), y1 = std::min(h - 1, y + r);
      for (int yy = y0; yy <= y1; ++yy) {
        const uint16_t* s = diff_.row(yy);
        for (int x = 0; x < w; ++x) v[x] += s[x];
      }
      const uint32_t rows = static_cast<uint32_t>(y1 - y0 + 1);
      const uint32_t full = static_cast<uint32_t>(2 * r + 1);
      uint32_t* c = cost_.row(y);
      uint32_t run = 0;
      for (int x = 0; x <= std::min(r, w - 1); ++x) run += v[x];
      for (int x = 0; x < w; ++x) {
        const int x0 = x - r, x1 = x + r;
        const uint32_t cols = static_cast<uint32_t>(std::min(w - 1, x1) - std::max(0, x0) + 1);
        c[x] = (rows == full && cols == full) ? run : run * (full * full) / (rows * cols);
        if (x1 + 1 < w) run += v[x1 + 1];
        if (x0 >= 0) run -= v[x0];
      }
    }
    for (int i = 0; i < w * h; ++i) {
      const uint32_t c = cost_.px[i];
      sum_.px[i] += c;
      if (c < best_.px[i]) {
        c_minus_.px[i] = d > -range_ ? prev_cost_.px[i] : kInf;
        best_.px[i] = c;
        best_d_.px[i] = static_cast<int16_t>(d);
        c_plus_.px[i] = kInf;
      } else if (best_d_.px[i] == d - 1) {
        c_plus_.px[i] = c;
      }
    }
    std::swap(cost_, prev_cost_);
  }
  const double candidates = 2.0 * range_ + 1.0;
  // Flat content matches everywhere: relative to at least 4 levels per
  // window pixel, its confidence stays near 0.
  const double floor = 4.0 * (2 * r + 1) * (2 * r + 1);
  for (int i = 0; i < w * h; ++i) {
    const double b = best_.px[i];
    double off = 0;
    if (c_minus_.px[i] != kInf && c_plus_.px[i] != kInf) off = parabola_offset(c_minus_.px[i], b, c_plus_.px[i]);
    disparity->px[i] = static_cast<float>(best_d_.px[i] + off);
    const double mean = static_cast<double>(sum_.px[i]) / candidates;
    confidence->px[i] = static_cast<float>(std::clamp((mean - b) / std::max(mean, floor), 0.0, 1.0));
  }
}

void warp_disparity_to_right(const PlaneF& left, PlaneF* right) {
  const int w = left.width, h = left.height;
  constexpr float kEmpty = -std::numeric_limits<float>::infinity();
  for (int y = 0; y < h; ++y) {
    const float* l = left.row(y);
    float* o = right->row(y);
    for (int x = 0; x < w; ++x) o[x] = kEmpty;
    for (int x = 0; x < w; ++x) {
      const int xr = static_cast<int>(std::lround(static_cast<float>(x) - l[x]));
      if (xr >= 0 && xr < w && l[x] > o[xr]) o[xr] = l[x];
    }
    // Holes: the farther of the nearest filled neighbours.
    float last = kEmpty;
    for (int x = 0; x < w; ++x) {
      if (o[x] != kEmpty) {
        last = o[x];
        continue;
      }
      int n = x + 1;
      while (n < w && o[n] == kEmpty) ++n;
      const float next = n < w ? o[n] : kEmpty;
      float fill = last == kEmpty ? next : next == kEmpty ? last : std::min(last, next);
      if (fill == kEmpty) fill = 0;
      for (int k = x; k < n; ++k) o[k] = fill;
      x = n - 1;
    }
  }
}

}  // namespace sr::analysis
