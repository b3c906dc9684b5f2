#pragma once
// Small image kernels of the significance stage, at the analysis resolution
// (about 320x180 per eye) and at its half, the "coarse" resolution used for
// block matching. Internal to runtime/analysis/.
//
// Every buffer is sized by an open()/allocate() call; the run functions never
// allocate. All loops run in a fixed order (no threads, no reductions whose
// order depends on the data), so results are the same bits on every run.
#include <cstdint>
#include <vector>

#include "platform/huge_pages.h"

namespace sr::analysis {

// A plane of samples, rows packed (stride == width).
template <typename T>
struct Plane {
  int width = 0, height = 0;
  HugePageVector<T> px;  // platform/huge_pages.h: sized at open
  void allocate(int w, int h, T value = T{}) {
    width = w;
    height = h;
    px.assign(static_cast<std::size_t>(w) * h, value);
  }
  T* row(int y) { return px.data() + static_cast<std::ptrdiff_t>(y) * width; }
  const T* row(int y) const { return px.data() + static_cast<std::ptrdiff_t>(y) * width; }
  T& at(int x, int y) { return px[static_cast<std::size_t>(y) * width + x]; }
  T at(int x, int y) const { return px[static_cast<std::size_t>(y) * width + x]; }
  int size() const { return width * height; }
};
using Plane8 = Plane<uint8_t>;
using PlaneF = Plane<float>;

// Area-average resampler from a plane of src_w x src_h to dst_w x dst_h
// (downscale only). Output pixel i covers source columns
// [floor(i * src_w / dst_w), floor((i + 1) * src_w / dst_w)), at least one.
// Sums rows first (a vectorisable pass over contiguous bytes), then columns;
// boxes taller than 5 rows are sampled every (rows / 3)-th row.
class BoxDownscaler {
 public:
  void open(int src_w, int src_h, int dst_w, int dst_h);
  // Fast: boxes of one width summed by a fixed-length loop, the rounding
  // division by a multiply with a 32-bit reciprocal checked exact for every
  // possible sum (else an exact 40-bit one).
  void run(const uint8_t* src, int src_stride, Plane8* dst);
  // Plain version of run(), the same bytes (tests/test_analysis_kernels.cpp).
  void run_reference(const uint8_t* src, int src_stride, Plane8* dst);

 private:
  int src_w_ = 0, src_h_ = 0, dst_w_ = 0, dst_h_ = 0;
  int box_w_ = 0;  // > 0: every box is box_w_ columns wide and boxes tile the row from 0
  std::vector<int> x0_, x1_, y0_, y1_;
  std::vector<uint16_t> acc_;
  std::vector<uint64_t> recip_;  // per output column, for recip_used_ rows per box
  int recip_used_ = -1;
  bool uniform_ok_ = false;      // recip32_, shift32_ divide exactly by recip_used_ * box_w_
  uint32_t recip32_ = 0;
  int shift32_ = 0;
};

// [1 2 1] x [1 2 1] / 16 blur, edges replicated. `tmp` is scratch of the
// same size.
void blur121(const Plane8& in, Plane8* tmp, Plane8* out);
// 2x2 mean (odd last column / row replicated); out is ceil(w/2) x ceil(h/2).
void half_size(const Plane8& in, Plane8* out);
// Box mean over a (2r+1)^2 window, edges clamped (the window shrinks).
void box_mean(const PlaneF& in, int radius, PlaneF* tmp, PlaneF* out);
// Box mean over a (2r+1)^2 window, edges clamped (the window shrinks).
// The plain version; box_mean above gives the same bits faster (interior
// columns of r = 1 and 2 by a fixed-length sum).
void box_mean_reference(const PlaneF& in, int radius, PlaneF* tmp, PlaneF* out);

// Box mean over a (2r+1)^2 window, edges clamped, for wide windows (the
// depth cue's plane fit, r ~ 20): O(1) per pixel through a summed-area table
// of the values in fixed point (kWideBoxFraction fractional bits, |value| <
// 2^20), whose integer sums are exact, so the result does not depend on the
// order of the additions. sat: (width + 1) * (height + 1) scratch.
inline constexpr int kWideBoxFraction = 20;
void wide_box_mean(const PlaneF& in, int radius, int64_t* sat, PlaneF* out);
// The same, each window summed directly (the plain version: the same bits).
void wide_box_mean_reference(const PlaneF& in, int radius, PlaneF* out);

// Quantiles of values in [0, 1] through a histogram of kQuantileBins bins:
// for each q[k], the upper edge of the first bin whose cumulative count
// reaches q[k] * count. One pass over the values for all nq quantiles.
// hist: scratch of 4 * kQuantileBins (four interleaved histograms, so the
// increments of a repeated bin do not wait on each other).
inline constexpr int kQuantileBins = 256;
void histogram_quantiles(const float* values, int count, const double* q, int nq, uint32_t* hist, float* out);
// The plain version, one quantile per pass.
float histogram_quantile_reference(const float* values, int count, double q);
// histogram_quantiles of the multiset holding values[i] weights[i] times
// (total = the sum of the weights): the same counts per bin, so the same
// quantiles as over the expanded values, in one pass over the distinct
// ones. hist: scratch of kQuantileBins.
void weighted_histogram_quantiles(const float* values, const uint32_t* weights, int count, int total, const double* q,
                                  int nq, uint32_t* hist, float* out);

// Bilinear upscale of `in` to out's size (pixel centres aligned), times `scale`.
// The plain version; BilinearUpscaler gives the same bits faster.
void upscale_bilinear(const PlaneF& in, float scale, PlaneF* out);

// upscale_bilinear with the sample positions and weights of every column and
// row computed once at open (by the same float expressions: same bits).
class BilinearUpscaler {
 public:
  void open(int in_w, int in_h, int out_w, int out_h);
  // in: in_w x in_h; out: out_w x out_h (the sizes given at open).
  void run(const PlaneF& in, float scale, PlaneF* out) const;

 private:
  std::vector<int32_t> x0_, x1_, y0_, y1_;
  std::vector<float> tx_, ty_;
  bool twice_ = false;  // out_w == 2 in_w and the tables follow the regular 2x pattern
  float tx_odd_ = 0, tx_even_ = 0;
};

// Global translation between two frames of one eye (coarse luma): the shift g
// that minimises the mean absolute difference cur(p) - prev(p - g), searched
// exhaustively at quarter size within +-range quarter pixels, refined at
// coarse size to +-1 and to sub-pixel by a parabola per axis. Units: coarse
// pixels; content moves by +g from prev to cur.
class GlobalMotion {
 public:
  void open(int coarse_w, int coarse_h, int range_quarter_px);
  void estimate(const Plane8& cur, const Plane8& prev, float* gx, float* gy);

 private:
  int range_ = 0;
  Plane8 qcur_, qprev_;
};

// Dense horizontal disparity of the left eye, d = x_left - x_right (coarse
// pixels; positive is nearer than the screen), by block matching of luma:
// absolute differences summed over a (2r+1)^2 window, winner takes all over
// [-range, range], parabolic sub-pixel refinement. `confidence` in [0, 1] is
// how much lower the best cost is than the mean cost over all candidates.
class DisparityMatcher {
 public:
  void open(int w, int h, int range, int radius);
  // Fast: running window sums, branch-free winner update, row by row over
  // all candidates (the working set stays in L1).
  void run(const Plane8& left, const Plane8& right, PlaneF* disparity, PlaneF* confidence);
  // Plain version of run(), the same bits (tests/test_analysis_kernels.cpp).
  void run_reference(const Plane8& left, const Plane8& right, PlaneF* disparity, PlaneF* confidence);
  int range() const { return range_; }

 private:
  int range_ = 0, radius_ = 0;
  Plane<uint16_t> diff_;
  Plane<uint32_t> vsum_;
  Plane<uint32_t> vrows_;  // run(): per candidate, the vertical window sums of the current row
  std::vector<int32_t> bd_row_;  // run(): the winning d of the current row, 32-bit like the costs
  Plane<uint32_t> cost_, prev_cost_, best_, c_minus_, c_plus_, sum_;
  Plane<int16_t> best_d_;
};

// The left disparity seen from the right eye: each left pixel x lands at
// x - d; the nearest (largest d) wins; holes take the smaller (farther) of
// their nearest filled neighbours on the row, as disocclusions show
// background.
void warp_disparity_to_right(const PlaneF& left_disparity, PlaneF* right_disparity);

}  // namespace sr::analysis
