#include "runtime/analysis/segmentation.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <utility>

namespace sr::analysis {

namespace {
// Edge weights are integers in quarter levels of 8-bit YUV (and saliency);
// larger distances saturate at the last bin.
constexpr int kWeightBins = 4096;
constexpr int32_t kNoCandidate = std::numeric_limits<int32_t>::max();
constexpr int kPrefetchAhead = 16;  // FH pass: edges between a prefetch and its use

inline uint64_t pack(int a, int b) { return static_cast<uint32_t>(a) | static_cast<uint64_t>(static_cast<uint32_t>(b)) << 32; }

// The colour distance of VolumeSegmenter::dist over a run of pixels, in a
// form the compiler vectorises (the saliency term is multiplied by its weight,
// which is 0 by default: the same integers as dist()). Integer only, so
// the AVX2 clone gives the same numbers as the baseline one.
// The thread sanitizer's runtime is not initialised yet when the dynamic
// loader runs an ifunc resolver (the resolver is instrumented and crashes),
// so TSan builds (SR_NO_IFUNC) keep the default clone only.
#ifdef SR_NO_IFUNC
#define SR_ROW_DIST_CLONES
#else
#define SR_ROW_DIST_CLONES __attribute__((target_clones("avx2", "default")))
#endif
// Saturated at max_w (the last weight bin) here, in the same vector loop.
SR_ROW_DIST_CLONES void row_dist(const uint8_t* const a[kFeatures], int ia, const uint8_t* const b[kFeatures], int ib, int len, int lq,
              int sq, int32_t max_w, int32_t* out) {
  const uint8_t *a0 = a[0] + ia, *a1 = a[1] + ia, *a2 = a[2] + ia, *a3 = a[3] + ia;
  const uint8_t *b0 = b[0] + ib, *b1 = b[1] + ib, *b2 = b[2] + ib, *b3 = b[3] + ib;
  for (int k = 0; k < len; ++k)
    out[k] = std::min(lq * std::abs(a0[k] - b0[k]) + 4 * (std::abs(a1[k] - b1[k]) + std::abs(a2[k] - b2[k])) +
                          sq * std::abs(a3[k] - b3[k]),
                      max_w);
}

// row_dist for the default weights (luma_weight_q 2, saliency_weight_q 0),
// as temporal_row_q2 below.
SR_ROW_DIST_CLONES void row_dist_q2(const uint8_t* const a[kFeatures], int ia, const uint8_t* const b[kFeatures], int ib, int len,
                                    int32_t max_w, int32_t* __restrict out) {
  const uint8_t *a0 = a[0] + ia, *a1 = a[1] + ia, *a2 = a[2] + ia;
  const uint8_t *b0 = b[0] + ib, *b1 = b[1] + ib, *b2 = b[2] + ib;
  for (int k = 0; k < len; ++k)
    out[k] = std::min(2 * std::abs(a0[k] - b0[k]) + 4 * (std::abs(a1[k] - b1[k]) + std::abs(a2[k] - b2[k])), max_w);
}

// The temporal edges of a row from the best candidates: the weight
// (saturated; -1 when no candidate lay in the frame) and the anchor node of
// the previous frame's object there (AVX2: the label lookups are gathers).
SR_ROW_DIST_CLONES void temporal_finish(const int32_t* __restrict best_w, const int32_t* __restrict best_j,
                                        const int32_t* __restrict prev_labels, int w, int anchor0, int32_t max_w,
                                        int32_t* __restrict weight, int32_t* __restrict to) {
  for (int x = 0; x < w; ++x) {
    const bool ok = best_w[x] != kNoCandidate;
    weight[x] = ok ? std::min(best_w[x], max_w) : -1;
    to[x] = ok ? anchor0 + prev_labels[ok ? best_j[x] : 0] : 0;
  }
}

// One temporal candidate over a run of pixels: the distance of row_dist
// (not saturated: candidates compare by their full distance) and the
// running best, strictly smaller wins (the first of equal distances stays).
// best_j gets j0 + k for pixel k. Fused so the distances are not stored and
// reloaded, and in the AVX2 clone, which has the 32-bit min and blends.
SR_ROW_DIST_CLONES void temporal_row(const uint8_t* const a[kFeatures], int ia, const uint8_t* const b[kFeatures], int ib, int len,
                                     int lq, int sq, int j0, int32_t* __restrict best_w, int32_t* __restrict best_j) {
  const uint8_t *a0 = a[0] + ia, *a1 = a[1] + ia, *a2 = a[2] + ia, *a3 = a[3] + ia;
  const uint8_t *b0 = b[0] + ib, *b1 = b[1] + ib, *b2 = b[2] + ib, *b3 = b[3] + ib;
  for (int k = 0; k < len; ++k) {
    const int32_t d = lq * std::abs(a0[k] - b0[k]) + 4 * (std::abs(a1[k] - b1[k]) + std::abs(a2[k] - b2[k])) +
                      sq * std::abs(a3[k] - b3[k]);
    const bool lt = d < best_w[k];
    best_w[k] = lt ? d : best_w[k];
    best_j[k] = lt ? j0 + k : best_j[k];
  }
}

// temporal_row for the default weights (luma_weight_q 2, saliency_weight_q
// 0): the same integers (0 x |dS| adds 0), without the multiplications by
// the run-time weights (a 32-bit vector multiply each, the slowest
// instruction of the loop) and without the saliency planes' loads.
SR_ROW_DIST_CLONES void temporal_row_q2(const uint8_t* const a[kFeatures], int ia, const uint8_t* const b[kFeatures], int ib,
                                        int len, int j0, int32_t* __restrict best_w, int32_t* __restrict best_j) {
  const uint8_t *a0 = a[0] + ia, *a1 = a[1] + ia, *a2 = a[2] + ia;
  const uint8_t *b0 = b[0] + ib, *b1 = b[1] + ib, *b2 = b[2] + ib;
  for (int k = 0; k < len; ++k) {
    const int32_t d = 2 * std::abs(a0[k] - b0[k]) + 4 * (std::abs(a1[k] - b1[k]) + std::abs(a2[k] - b2[k]));
    const bool lt = d < best_w[k];
    best_w[k] = lt ? d : best_w[k];
    best_j[k] = lt ? j0 + k : best_j[k];
  }
}

// The stereo edge of each pixel of a left row: the best of the right pixels
// xr0 - 1, xr0, xr0 + 1 (xr0 = x - d rounded half away from zero, as
// std::lround; v - trunc(v) is exact, so no libm call) that lie
// in the row, the first of equal distances winning, as the plain loop of
// segmentation_ref.cpp. The right row's features are packed one pixel per
// 32-bit word (Y | U << 8 | V << 16 | S << 24) so the three candidates are
// 32-bit gathers, which vectorise; byte gathers do not. best_x: -1 when no
// candidate lies in the row.
// (__restrict: the scratch rows are distinct buffers; without it the gathers
// could alias the stores and GCC keeps the loop scalar.)
SR_ROW_DIST_CLONES void stereo_row(const uint8_t* const a[kFeatures], int ia, const uint32_t* __restrict packed_right,
                                   const float* __restrict disparity, int w, int lq, int sq, int32_t* __restrict xr0,
                                   int32_t* __restrict best_w, int32_t* __restrict best_x) {
  const uint8_t *a0 = a[0] + ia, *a1 = a[1] + ia, *a2 = a[2] + ia, *a3 = a[3] + ia;
  for (int x = 0; x < w; ++x) {
    const float v = static_cast<float>(x) - disparity[x];
    const int t = static_cast<int>(v);
    const float fr = v - static_cast<float>(t);
    xr0[x] = t + static_cast<int>(fr >= 0.5f) - static_cast<int>(fr <= -0.5f);
    best_w[x] = 0, best_x[x] = -1;
  }
  // One pass per candidate, each a branch-free loop (selects, not jumps).
  for (int c = -1; c <= 1; ++c)
    for (int x = 0; x < w; ++x) {
      const int xr = xr0[x] + c;
      const bool in = static_cast<unsigned>(xr) < static_cast<unsigned>(w);
      // Word 0 when !in (masked, not selected: GCC then gathers).
      const uint32_t q = packed_right[xr & -static_cast<int>(in)];
      const int32_t d = lq * std::abs(a0[x] - static_cast<int>(q & 255u)) +
                        4 * (std::abs(a1[x] - static_cast<int>((q >> 8) & 255u)) +
                             std::abs(a2[x] - static_cast<int>((q >> 16) & 255u))) +
                        sq * std::abs(a3[x] - static_cast<int>(q >> 24));
      const bool take = in & ((best_x[x] < 0) | (d < best_w[x]));
      best_w[x] = take ? d : best_w[x];
      best_x[x] = take ? xr : best_x[x];
    }
}

// stereo_row for the default weights, as temporal_row_q2.
SR_ROW_DIST_CLONES void stereo_row_q2(const uint8_t* const a[kFeatures], int ia, const uint32_t* __restrict packed_right,
                                      const float* __restrict disparity, int w, int32_t* __restrict xr0,
                                      int32_t* __restrict best_w, int32_t* __restrict best_x) {
  const uint8_t *a0 = a[0] + ia, *a1 = a[1] + ia, *a2 = a[2] + ia;
  for (int x = 0; x < w; ++x) {
    const float v = static_cast<float>(x) - disparity[x];
    const int t = static_cast<int>(v);
    const float fr = v - static_cast<float>(t);
    xr0[x] = t + static_cast<int>(fr >= 0.5f) - static_cast<int>(fr <= -0.5f);
    best_w[x] = 0, best_x[x] = -1;
  }
  // One pass per candidate, each a branch-free loop (selects, not jumps).
  for (int c = -1; c <= 1; ++c)
    for (int x = 0; x < w; ++x) {
      const int xr = xr0[x] + c;
      const bool in = static_cast<unsigned>(xr) < static_cast<unsigned>(w);
      // Word 0 when !in (masked, not selected: GCC then gathers).
      const uint32_t q = packed_right[xr & -static_cast<int>(in)];
      const int32_t d = 2 * std::abs(a0[x] - static_cast<int>(q & 255u)) +
                        4 * (std::abs(a1[x] - static_cast<int>((q >> 8) & 255u)) +
                             std::abs(a2[x] - static_cast<int>((q >> 16) & 255u)));
      const bool take = in & ((best_x[x] < 0) | (d < best_w[x]));
      best_w[x] = take ? d : best_w[x];
      best_x[x] = take ? xr : best_x[x];
    }
}
}  // namespace

void VolumeSegmenter::open(const SegmenterSettings& settings) {
  s_ = settings;
  n_ = s_.width * s_.height;
  eyes_ = s_.stereo ? 2 : 1;
  const std::size_t pixels = static_cast<std::size_t>(eyes_) * n_;
  const std::size_t nodes = 2 * pixels;  // pixels + at most one anchor per pixel
  parent_.assign(nodes, 0);
  node_.assign(nodes, Node{-1, 0.0f, 0, 0, 0});
  w_right_.assign(pixels, -1), w_down_.assign(pixels, -1), w_time_.assign(pixels, -1), to_time_.assign(pixels, 0);
  w_stereo_.assign(n_, -1), to_stereo_.assign(n_, 0);
  best_w_.assign(s_.width, 0), best_j_.assign(s_.width, 0), packed_.assign(s_.width, 0), xr0_.assign(s_.width, 0);
  const std::size_t edges = static_cast<std::size_t>(n_) * (s_.stereo ? 7 : 3);
  sorted_.assign(edges + kPrefetchAhead, 0);  // + a tail the prefetch may read: pairs of valid nodes (0 or stale edges)
  bucket_.assign(kWeightBins + 1, 0);
  hist_.assign(2 * 7 * (kWeightBins + 1), 0);  // build_edges: 7 histograms, even and odd copies
  cursor_.assign(5 * kWeightBins, 0);
  small_.assign(nodes, 0);
  small_edges_.assign(edges, 0), small_w_.assign(edges, 0);
  run_start_.assign(pixels, 0);
  comp0_.assign(pixels, 0), compact_of_.assign(nodes, -1), reg_.assign(pixels, Region{});
  pairs_.assign(4 * pixels, 0), scount_.assign(pixels, 0);
  for (int e = 0; e < 2; ++e) {
    labels_[e].assign(e < eyes_ ? n_ : 0, 0);
    prev_labels_[e].assign(e < eyes_ ? n_ : 0, 0);
    for (int p = 0; p < kFeatures; ++p) prev_feat_[e][p].allocate(e < eyes_ ? s_.width : 0, e < eyes_ ? s_.height : 0);
  }
  comp_of_root_.assign(pixels, -1);
  boundary_.assign(pixels, 0), vote_.assign(pixels, 0), cand_.assign(pixels, -1), contact_.assign(pixels, 0);
  dsum_.assign(pixels, 0.0), dcount_.assign(pixels, 0);
  sy_.assign(pixels, 0.0), su_.assign(pixels, 0.0), sv_.assign(pixels, 0.0), ss_.assign(pixels, 0.0);
  ids_.assign(pixels, 0), prev_ids_.assign(pixels, 0), prev_of_.assign(pixels, -1);
  comp_size_.assign(pixels, 0), prev_size_.assign(pixels, 0);
  comp_int_.assign(pixels, 0), prev_int_.assign(pixels, 0);
  reset();
}

void VolumeSegmenter::reset() {
  have_prev_ = false;
  prev_count_ = 0;
}

int VolumeSegmenter::find(int a) {
  // Path halving: iterative, no recursion depth to worry about.
  int32_t* par = parent_.data();
  while (par[a] != a) {
    par[a] = par[par[a]];
    a = par[a];
  }
  return a;
}

void VolumeSegmenter::unite(int ra, int rb, uint16_t w, bool post) {
  Node* nd = node_.data();
  if (nd[ra].total_size < nd[rb].total_size || (nd[ra].total_size == nd[rb].total_size && rb < ra)) std::swap(ra, rb);
  parent_[rb] = ra;
  Node& A = nd[ra];
  const Node& B = nd[rb];
  A.total_size += B.total_size;
  if (A.anchor < 0) A.anchor = B.anchor;
  uint16_t in = std::max(A.in, B.in);
  // FH: edges arrive in increasing weight, so the merging edge is the
  // largest of the new component's minimum spanning tree. The size pass is
  // not evidence of similarity and leaves the internal difference alone.
  if (!post) in = std::max(in, w);
  A.in = in;
  A.in_prev = std::max(A.in_prev, B.in_prev);
  A.thr = static_cast<float>(std::max(A.in, A.in_prev)) + 4.0f * s_.k / static_cast<float>(std::max(1, A.total_size));
}

int VolumeSegmenter::rfind(int a) {
  Region* r = reg_.data();
  while (r[a].parent != a) {
    r[a].parent = r[r[a].parent].parent;
    a = r[a].parent;
  }
  return a;
}

// unite(ra, rb, 0, true) on the compact regions: the same winner (larger
// total size, then the smaller union-find index), the same sums.
int VolumeSegmenter::runite(int ra, int rb) {
  Region* r = reg_.data();
  if (r[ra].total_size < r[rb].total_size || (r[ra].total_size == r[rb].total_size && r[rb].node < r[ra].node))
    std::swap(ra, rb);
  r[rb].parent = ra;
  r[ra].total_size += r[rb].total_size;
  r[ra].cur_size += r[rb].cur_size;
  if (r[ra].anchor < 0) r[ra].anchor = r[rb].anchor;
  r[ra].in = std::max(r[ra].in, r[rb].in);
  r[ra].in_prev = std::max(r[ra].in_prev, r[rb].in_prev);
  return ra;
}

// The weights of every edge by kind (vectorisable passes over rows), then a
// counting sort that scatters them in the generation order of the plain
// version (segmentation_ref.cpp): spatial per eye (right, down per pixel),
// stereo, temporal per eye. Ties keep that order.
void VolumeSegmenter::build_edges(const uint8_t* const f[2][kFeatures], const uint8_t* const pf[2][kFeatures],
                                  const PlaneF* disparity, float gx, float gy) {
  const int w = s_.width, h = s_.height, n = n_;
  const int pixels = eyes_ * n;
  const int lq = s_.luma_weight_q, sq = s_.saliency_weight_q;
  const bool default_q = lq == 2 && sq == 0;  // the weights of the *_q2 row kernels
  constexpr int32_t kMaxW = kWeightBins - 1;
  // Spatial edges.
  for (int e = 0; e < eyes_; ++e) {
    const int base = e * n;
    for (int y = 0; y < h; ++y) {
      int32_t* wr = w_right_.data() + base + y * w;
      int32_t* wd = w_down_.data() + base + y * w;
      if (default_q) row_dist_q2(f[e], y * w, f[e], y * w + 1, w - 1, kMaxW, wr);
      else row_dist(f[e], y * w, f[e], y * w + 1, w - 1, lq, sq, kMaxW, wr);
      wr[w - 1] = -1;
      if (y + 1 >= h) std::fill(wd, wd + w, -1);
      else if (default_q) row_dist_q2(f[e], y * w, f[e], y * w + w, w, kMaxW, wd);
      else row_dist(f[e], y * w, f[e], y * w + w, w, lq, sq, kMaxW, wd);
    }
  }
  // Stereo edges: the best of three candidates around the coarse disparity
  // (the disparity comes from a half-resolution matcher, so +-1 px).
  const bool stereo = eyes_ == 2 && disparity != nullptr;
  if (stereo) {
    int32_t* bw = best_w_.data();
    int32_t* bx = best_j_.data();
    uint32_t* pr = packed_.data();
    for (int y = 0; y < h; ++y) {
      const uint8_t *r0 = f[1][0] + y * w, *r1 = f[1][1] + y * w, *r2 = f[1][2] + y * w, *r3 = f[1][3] + y * w;
      for (int x = 0; x < w; ++x)
        pr[x] = static_cast<uint32_t>(r0[x]) | static_cast<uint32_t>(r1[x]) << 8 | static_cast<uint32_t>(r2[x]) << 16 |
                static_cast<uint32_t>(r3[x]) << 24;
      if (default_q) stereo_row_q2(f[0], y * w, pr, disparity->px.data() + y * w, w, xr0_.data(), bw, bx);
      else stereo_row(f[0], y * w, pr, disparity->px.data() + y * w, w, lq, sq, xr0_.data(), bw, bx);
      int32_t* ws = w_stereo_.data() + y * w;
      int32_t* ts = to_stereo_.data() + y * w;
      for (int x = 0; x < w; ++x) {
        ws[x] = bx[x] >= 0 ? std::min(bw[x], kMaxW) : -1;
        ts[x] = n + y * w + bx[x];
      }
    }
  }
  // Temporal edges to the previous frame's objects (anchors), along the
  // global motion, the best of five candidates (objects move on their own
  // by a pixel or so per frame at this resolution); candidates in a fixed
  // order, the first of equal distances wins.
  if (have_prev_) {
    const int ox = static_cast<int>(std::lround(gx)), oy = static_cast<int>(std::lround(gy));
    static constexpr int kDx[5] = {0, -1, 1, 0, 0}, kDy[5] = {0, 0, 0, -1, 1};
    int32_t* bw = best_w_.data();
    int32_t* bj = best_j_.data();
    for (int e = 0; e < eyes_; ++e) {
      const int base = e * n;
      const int32_t* pl = prev_labels_[e].data();
      for (int y = 0; y < h; ++y) {
        std::fill(bw, bw + w, kNoCandidate);
        for (int c = 0; c < 5; ++c) {
          const int py = y - oy + kDy[c];
          if (py < 0 || py >= h) continue;
          const int dx = kDx[c] - ox;  // px = x + dx
          const int x0 = std::max(0, -dx), x1 = std::min(w, w - dx);
          if (x0 >= x1) continue;
          if (default_q)
            temporal_row_q2(f[e], y * w + x0, pf[e], py * w + x0 + dx, x1 - x0, py * w + dx + x0, bw + x0, bj + x0);
          else
            temporal_row(f[e], y * w + x0, pf[e], py * w + x0 + dx, x1 - x0, lq, sq, py * w + dx + x0, bw + x0, bj + x0);
        }
        temporal_finish(bw, bj, pl, w, pixels, kMaxW, w_time_.data() + base + y * w, to_time_.data() + base + y * w);
      }
    }
  }
  // Counting sort by weight, ties in generation order. Within one weight
  // the generation order is five streams one after the other: the spatial
  // edges of the left eye (right, down per pixel), of the right eye, the
  // stereo edges, the temporal edges of the left eye, of the right eye. Each
  // stream gets its own start in every bucket, so the streams scatter
  // independently (the same positions in any interleaving). Most weights
  // repeat (flat areas) and a cursor incremented again at once waits for
  // its own store: one histogram per weight array and one cursor per stream
  // keep those chains apart.
  constexpr int kH = kWeightBins + 1;
  constexpr int kStreams = 5;
  int32_t* hist = hist_.data();  // 7 histograms: right0, down0, right1, down1, stereo, time0, time1
  std::fill(hist_.begin(), hist_.end(), 0);
  const int32_t* wr = w_right_.data();
  const int32_t* wd = w_down_.data();
  const int32_t* ws = w_stereo_.data();
  const int32_t* wt = w_time_.data();
  const bool two = eyes_ == 2;
  // Two copies of each histogram, for even and odd i, so a run of equal
  // weights makes two chains of increments, not one; folded after (integer
  // counts: the same totals).
  constexpr int kOdd = 7 * kH;
  auto count = [&](const int32_t* v, int len, int32_t* hh) {
    int32_t* ho = hh + kOdd;
    int i = 0;
    for (; i + 2 <= len; i += 2) hh[v[i] + 1] += 1, ho[v[i + 1] + 1] += 1;  // bin 0: absent edges (-1)
    for (; i < len; ++i) hh[v[i] + 1] += 1;
  };
  auto count2 = [&](const int32_t* v, const int32_t* u, int len, int32_t* hv, int32_t* hu) {
    int32_t *vo = hv + kOdd, *uo = hu + kOdd;
    int i = 0;
    for (; i + 2 <= len; i += 2) hv[v[i] + 1] += 1, hu[u[i] + 1] += 1, vo[v[i + 1] + 1] += 1, uo[u[i + 1] + 1] += 1;
    for (; i < len; ++i) hv[v[i] + 1] += 1, hu[u[i] + 1] += 1;
  };
  count2(wr, wd, n, hist, hist + kH);
  if (two) count2(wr + n, wd + n, n, hist + 2 * kH, hist + 3 * kH);
  if (stereo) {
    if (have_prev_) count2(ws, wt, n, hist + 4 * kH, hist + 5 * kH);
    else count(ws, n, hist + 4 * kH);
  } else if (have_prev_) {
    count(wt, n, hist + 5 * kH);
  }
  if (have_prev_ && two) count(wt + n, n, hist + 6 * kH);
  for (int k = 0; k < 7 * kH; ++k) hist[k] += hist[kOdd + k];
  // cur[k * kWeightBins + b]: where stream k's edges of weight b go;
  // bucket[b]: where weight b ends (the FH pass walks the buckets).
  int32_t* cur = cursor_.data();
  int32_t* bucket = bucket_.data();
  {
    const int32_t *h0 = hist + 1, *h1 = hist + kH + 1, *h2 = hist + 2 * kH + 1, *h3 = hist + 3 * kH + 1;
    const int32_t *h4 = hist + 4 * kH + 1, *h5 = hist + 5 * kH + 1, *h6 = hist + 6 * kH + 1;
    int32_t pos = 0;
    for (int wb = 0; wb < kWeightBins; ++wb) {
      cur[wb] = pos, pos += h0[wb] + h1[wb];
      cur[kWeightBins + wb] = pos, pos += h2[wb] + h3[wb];
      cur[2 * kWeightBins + wb] = pos, pos += h4[wb];
      cur[3 * kWeightBins + wb] = pos, pos += h5[wb];
      cur[4 * kWeightBins + wb] = pos, pos += h6[wb];
      bucket[wb] = pos;
    }
  }
  static_assert(kStreams * kWeightBins <= kStreams * kH, "cursor_ size");
  uint64_t* out = sorted_.data();
  int32_t *c0 = cur, *c1 = cur + kWeightBins, *c2 = cur + 2 * kWeightBins, *c3 = cur + 3 * kWeightBins,
          *c4 = cur + 4 * kWeightBins;
  auto spatial = [&](int32_t* c, int i) {
    if (wr[i] >= 0) out[c[wr[i]]++] = pack(i, i + 1);
    if (wd[i] >= 0) out[c[wd[i]]++] = pack(i, i + w);
  };
  const int32_t* ts = to_stereo_.data();
  const int32_t* tt = to_time_.data();
  if (two && stereo && have_prev_) {
    // The usual frame: the five streams side by side.
    for (int i = 0; i < n; ++i) {
      spatial(c0, i), spatial(c1, n + i);
      if (ws[i] >= 0) out[c2[ws[i]]++] = pack(i, ts[i]);
      if (wt[i] >= 0) out[c3[wt[i]]++] = pack(i, tt[i]);
      if (wt[n + i] >= 0) out[c4[wt[n + i]]++] = pack(n + i, tt[n + i]);
    }
  } else {
    for (int i = 0; i < n; ++i) spatial(c0, i);
    if (two)
      for (int i = n; i < 2 * n; ++i) spatial(c1, i);
    if (stereo)
      for (int i = 0; i < n; ++i)
        if (ws[i] >= 0) out[c2[ws[i]]++] = pack(i, ts[i]);
    if (have_prev_) {
      for (int i = 0; i < n; ++i)
        if (wt[i] >= 0) out[c3[wt[i]]++] = pack(i, tt[i]);
      if (two)
        for (int i = n; i < 2 * n; ++i)
          if (wt[i] >= 0) out[c4[wt[i]]++] = pack(i, tt[i]);
    }
  }
  edges_ = bucket[kWeightBins - 1];  // every edge
  edges_stereo_ = stereo, edges_time_ = have_prev_;
}

void VolumeSegmenter::run(const Plane8* const left[kFeatures], const Plane8* const right[kFeatures], const PlaneF* disparity,
                          float gx, float gy) {
  const int n = n_;
  const int pixels = eyes_ * n;
  const uint8_t* f[2][kFeatures];
  const uint8_t* pf[2][kFeatures];
  for (int p = 0; p < kFeatures; ++p) {
    f[0][p] = left[p]->px.data();
    f[1][p] = eyes_ == 2 ? right[p]->px.data() : nullptr;
    pf[0][p] = prev_feat_[0][p].px.data();
    pf[1][p] = eyes_ == 2 ? prev_feat_[1][p].px.data() : nullptr;
  }
  // The labels of the last run become the previous frame's (a swap, not a
  // copy; labels_ is rewritten below).
  for (int e = 0; e < 2; ++e) std::swap(labels_[e], prev_labels_[e]);
  build_edges(f, pf, disparity, gx, gy);

  // Union-find initial state.
  const float k4 = 4.0f * s_.k;
  Node* nd = node_.data();
  for (int i = 0; i < pixels; ++i) {
    parent_[i] = i;
    nd[i] = Node{-1, k4, 1, 0, 0};
  }
  const int anchors = have_prev_ ? prev_count_ : 0;
  for (int j = 0; j < anchors; ++j) {
    const int a = pixels + j;
    const int32_t total = std::max(1, prev_size_[j]);
    parent_[a] = a;
    nd[a] = Node{j, static_cast<float>(prev_int_[j]) + k4 / static_cast<float>(total), total, 0, prev_int_[j]};
  }
  // FH merging, bucket by bucket (the weight is the bucket's).
  const uint64_t* sorted = sorted_.data();
  for (int b = 0, lo = 0; b < kWeightBins; ++b) {
    const int hi = bucket_[b];
    const float wt = static_cast<float>(b);
    for (int i = lo; i < hi; ++i) {
      // Edges of one weight jump across the frame: ask for the nodes ahead.
      // (sorted_ has kPrefetchAhead entries past any E, all valid nodes,
      // so no bound test.)
      __builtin_prefetch(&parent_[sorted[i + kPrefetchAhead] & 0xffffffffu]);
      __builtin_prefetch(&parent_[sorted[i + kPrefetchAhead] >> 32]);
      const int na = static_cast<int>(sorted[i] & 0xffffffffu), nb = static_cast<int>(sorted[i] >> 32);
      // One parent: one component (most edges inside flat areas), no walk.
      // Only the walks change (path halving); the sets and roots do not.
      if (parent_[na] == parent_[nb]) continue;
      const int ra = find(na), rb = find(nb);
      if (ra == rb) continue;
      if (nd[ra].anchor >= 0 && nd[rb].anchor >= 0) continue;  // two objects of the past stay apart
      if (wt <= nd[ra].thr && wt <= nd[rb].thr) unite(ra, rb, static_cast<uint16_t>(b), false);
    }
    lo = hi;
  }
  // Small components join their lightest neighbour. A lone anchor (no pixel
  // of this frame) is not small: it is an object that may have left.
  // Components only grow, so an edge between two components that already
  // hold min_size pixels each can never merge here: only edges touching a
  // smaller FH component (or a lone anchor, which may take a small one) are
  // looked at, in the same sorted order.
  const int min_size = s_.min_size;
  const int nodes = pixels + anchors;
  uint8_t* small = small_.data();
  // Every node then points at its root (full compression: the sets and
  // roots are unchanged), so the lookups below and in the compact pass are
  // short.
  // A node whose parent is the previous node's parent (neighbours in one
  // component, the usual case) shares its root and flag: no walk. The
  // roots never change, and every node ends pointing at its root either
  // way, so only the path halving of the skipped walks differs.
  for (int i = 0, last_p = -1, last_r = 0; i < nodes; ++i) {
    const int p = parent_[i];
    if (p == last_p) {
      parent_[i] = last_r;
      small[i] = small[i - 1];
      continue;
    }
    const int r = find(i);
    parent_[i] = r;
    small[i] = cur_size(r) < min_size;
    last_p = p, last_r = r;
  }
  // The edges touching a small node, in generation order (the scatter
  // order of build_edges: right and down per pixel, stereo, temporal), read
  // from the weight arrays; then a stable counting sort by weight. That is
  // the order in which the loop over all of sorted_ met them, at a few
  // instructions per pixel instead of two random lookups per edge.
  {
    const int w = s_.width;
    const int32_t* wr = w_right_.data();
    const int32_t* wd = w_down_.data();
    uint64_t* se = small_edges_.data();
    uint16_t* sw = small_w_.data();
    int m = 0;
    auto take = [&](int a, int b, int32_t wgt) { se[m] = pack(a, b), sw[m] = static_cast<uint16_t>(wgt), ++m; };
    auto spatial = [&](int j) {
      if (wr[j] >= 0 && (small[j] | small[j + 1])) take(j, j + 1, wr[j]);
      if (wd[j] >= 0 && (small[j] | small[j + w])) take(j, j + w, wd[j]);
    };
    // Eight pixels at a time: none of them, their right or their lower
    // neighbours small (the usual case) skips them. small_ holds 2 x pixels
    // entries, so the reads stay inside it; the flags past the nodes of this
    // frame only ever ask for the exact test, whose absent edges (-1) drop.
    const int small_len = static_cast<int>(small_.size());
    int i = 0;
    for (; i + 8 <= pixels && i + w + 8 <= small_len; i += 8) {
      uint64_t s0, s1, s2;
      std::memcpy(&s0, small + i, 8), std::memcpy(&s1, small + i + 1, 8), std::memcpy(&s2, small + i + w, 8);
      if ((s0 | s1 | s2) == 0) continue;
      for (int j = i; j < i + 8; ++j) spatial(j);
    }
    for (; i < pixels; ++i) spatial(i);
    if (edges_stereo_) {
      const int32_t* ws = w_stereo_.data();
      const int32_t* ts = to_stereo_.data();
      for (int j = 0; j < n; ++j)
        if ((small[j] | small[ts[j]]) && ws[j] >= 0) take(j, ts[j], ws[j]);
    }
    if (edges_time_) {
      const int32_t* wt = w_time_.data();
      const int32_t* tt = to_time_.data();
      for (int j = 0; j < pixels; ++j)
        if ((small[j] | small[tt[j]]) && wt[j] >= 0) take(j, tt[j], wt[j]);
    }
    int32_t* cnt = hist_.data();  // free after build_edges
    std::fill(cnt, cnt + kWeightBins + 1, 0);
    for (int k = 0; k < m; ++k) ++cnt[sw[k] + 1];
    for (int b = 0; b < kWeightBins; ++b) cnt[b + 1] += cnt[b];
    uint64_t* ordered = sorted_.data();  // free after the FH pass
    for (int k = 0; k < m; ++k) ordered[cnt[sw[k]]++] = se[k];
    for (int k = 0; k < m; ++k) {
      const int a = static_cast<int>(ordered[k] & 0xffffffffu), b = static_cast<int>(ordered[k] >> 32);
      const int ra = find(a), rb = find(b);
      if (ra == rb) continue;
      if (nd[ra].anchor >= 0 && nd[rb].anchor >= 0) continue;
      const int32_t ca = cur_size(ra), cb = cur_size(rb);
      const bool small_a = ca > 0 && ca < min_size;
      const bool small_b = cb > 0 && cb < min_size;
      if (small_a || small_b) unite(ra, rb, 0, true);
    }
  }

  // Compact regions, in pixel order: the region passes work on a few hundred
  // entries instead of every node.
  // A pixel with the same parent as the one before has its root.
  regions_ = 0;
  for (int i = 0, last_parent = -1, last_c = 0; i < pixels; ++i) {
    if (parent_[i] != last_parent) {
      last_parent = parent_[i];
      const int r = find(i);
      int c = compact_of_[r];
      if (c < 0) {
        c = regions_++;
        compact_of_[r] = c;
        reg_[c] = Region{c, nd[r].anchor, nd[r].total_size, cur_size(r), r, nd[r].in, nd[r].in_prev};
      }
      last_c = c;
    }
    comp0_[i] = last_c;
  }
  for (int c = 0; c < regions_; ++c) compact_of_[reg_[c].node] = -1;
  merge_enclosed(disparity, f);
  merge_shading();

  // Compact labels, in pixel order (left eye first): deterministic ids.
  count_ = 0;
  for (int e = 0; e < eyes_; ++e) {
    int32_t* lab = labels_[e].data();
    const int32_t* comp = comp0_.data() + e * n;
    // A pixel of the same compact region as the one before has its label.
    for (int i = 0, last_comp = -1, last_c = 0; i < n; ++i) {
      if (comp[i] != last_comp) {
        last_comp = comp[i];
        const int r = rfind(last_comp);
        int c = comp_of_root_[r];
        if (c < 0) {
          c = count_++;
          comp_of_root_[r] = c;
          const int a = reg_[r].anchor;
          ids_[c] = a >= 0 ? prev_ids_[a] : next_id_++;
          prev_of_[c] = a;
          comp_size_[c] = reg_[r].cur_size;
          comp_int_[c] = reg_[r].in;
        }
        last_c = c;
      }
      lab[i] = last_c;
    }
  }
  std::fill(comp_of_root_.begin(), comp_of_root_.begin() + regions_, -1);

  // This frame becomes the previous one (its labels by the swap at the
  // start of the next run()).
  for (int e = 0; e < eyes_; ++e) {
    const Plane8* const* src = e == 0 ? left : right;
    for (int p = 0; p < kFeatures; ++p) std::memcpy(prev_feat_[e][p].px.data(), src[p]->px.data(), n);
  }
  std::copy(ids_.begin(), ids_.begin() + count_, prev_ids_.begin());
  std::copy(comp_size_.begin(), comp_size_.begin() + count_, prev_size_.begin());
  std::copy(comp_int_.begin(), comp_int_.begin() + count_, prev_int_.begin());
  prev_count_ = count_;
  have_prev_ = true;
}

// Level 2 of the hierarchy, kept to what texture needs: a region almost
// entirely enclosed by one other, much larger region at the same depth is a
// part of it (the dots, stripes and specular spots of a textured object), not
// an object of its own. A region in front of its surroundings (a nearer
// disparity) stays separate: that is an object in front of the background.
// Border pixels count as contact with the outside, so nothing touching the
// frame edge is enclosed. The enclosing region is found by a majority vote
// over the region's boundary (Boyer-Moore), then counted exactly: linear time.
void VolumeSegmenter::merge_enclosed(const PlaneF* disparity, const uint8_t* const f[2][kFeatures]) {
  const int w = s_.width, h = s_.height, n = n_;
  const int R = regions_;
  Region* reg = reg_.data();
  const int32_t* comp = comp0_.data();  // every region is its own root here
  for (int i = 0; i < R; ++i) boundary_[i] = 0, vote_[i] = 0, cand_[i] = -1, contact_[i] = 0;
  for (int i = 0; i < R; ++i) dsum_[i] = 0, dcount_[i] = 0;
  for (int i = 0; i < R; ++i) sy_[i] = su_[i] = sv_[i] = ss_[i] = 0, scount_[i] = 0;
  auto vote = [&](int r, int other) {
    ++boundary_[r];
    if (vote_[r] == 0) cand_[r] = other, vote_[r] = 1;
    else vote_[r] += cand_[r] == other ? 1 : -1;
  };
  // One pass over the pixels, a run of one region at a time (rows hold a
  // few dozen runs): the votes, the border and disparity counts, the colour
  // sums of merge_shading, the list of neighbouring pixel pairs in two
  // regions in scan order (the second vote pass and merge_shading only look
  // at those), and the first pixel of every run (for the decision pass).
  // The votes are cast in the order of the per-pixel scan: at each pixel its
  // right neighbour, then the one below; inside a run only the last pixel
  // has a right neighbour of another region. Boyer-Moore depends on that
  // order; the counts do not.
  int32_t* pairs = pairs_.data();
  int np = 0;
  int32_t* runs = run_start_.data();
  int nr = 0;
  auto vote_pair = [&](int r, int q) { vote(r, q), vote(q, r), pairs[np++] = r, pairs[np++] = q; };
  for (int e = 0; e < eyes_; ++e) {
    const bool with_disp = e == 0 && disparity;
    for (int y = 0; y < h; ++y) {
      const int row = e * n + y * w;
      const int32_t* cr = comp + row;
      const int32_t* cd = y + 1 < h ? cr + w : nullptr;
      const uint8_t *f0 = f[e][0] + y * w, *f1 = f[e][1] + y * w, *f2 = f[e][2] + y * w, *f3 = f[e][3] + y * w;
      const float* dr = with_disp ? disparity->px.data() + y * w : nullptr;
      // Border pixels count as contact with the outside, each once.
      if (y == 0 || y == h - 1) {
        for (int x = 0; x < w; ++x) ++boundary_[cr[x]];
      } else {
        ++boundary_[cr[0]];
        if (w > 1) ++boundary_[cr[w - 1]];
      }
      for (int x0 = 0; x0 < w;) {
        const int r = cr[x0];
        // The end of the run: eight pixels at a time while they all match.
        int x1 = x0 + 1;
        for (; x1 + 8 <= w; x1 += 8) {
          int32_t diff = 0;
          for (int k = 0; k < 8; ++k) diff |= cr[x1 + k] ^ r;
          if (diff != 0) break;
        }
        while (x1 < w && cr[x1] == r) ++x1;
        runs[nr++] = row + x0;
        const int len = x1 - x0;
        // Colour sums: integers, exact in double in any grouping (below
        // 2^53). The disparity sum (float into double, where order matters)
        // continues the region's in pixel order.
        int32_t cy = 0, cu = 0, cv = 0, cs = 0;
        for (int x = x0; x < x1; ++x) cy += f0[x], cu += f1[x], cv += f2[x], cs += f3[x];
        sy_[r] += static_cast<double>(cy), su_[r] += static_cast<double>(cu - 128 * len),
            sv_[r] += static_cast<double>(cv - 128 * len), ss_[r] += static_cast<double>(cs);
        scount_[r] += len;
        if (with_disp) {
          double d = dsum_[r];
          for (int x = x0; x < x1; ++x) d += dr[x];
          dsum_[r] = d, dcount_[r] += len;
        }
        if (cd) {
          int x = x0;
          for (; x + 8 <= x1 - 1; x += 8) {
            int32_t diff = 0;
            for (int k = 0; k < 8; ++k) diff |= cd[x + k] ^ r;
            if (diff == 0) continue;
            for (int k = 0; k < 8; ++k)
              if (cd[x + k] != r) vote_pair(r, cd[x + k]);
          }
          for (; x < x1 - 1; ++x)
            if (cd[x] != r) vote_pair(r, cd[x]);
        }
        if (x1 < w) vote_pair(r, cr[x1]);
        if (cd && cd[x1 - 1] != r) vote_pair(r, cd[x1 - 1]);
        x0 = x1;
      }
    }
  }
  pairs_used_ = np;
  runs_ = nr;
  for (int k = 0; k < np; k += 2) {
    const int r = pairs[k], q = pairs[k + 1];
    contact_[r] += cand_[r] == q ? 1 : 0;
    contact_[q] += cand_[q] == r ? 1 : 0;
  }
  const int tiny_hole = static_cast<int>(s_.tiny_hole_fraction * eyes_ * n);
  // The decisions, in the order of the per-pixel scan: at each pixel, its
  // region's current root is decided unless it was already. The pixels of
  // a run share their compact region, so after a pixel finds its root
  // decided the rest of the run does too; a decision (a merge) can give the
  // next pixel of the run a new, undecided root, so a run visits at most
  // its length of roots, as that many pixels did.
  auto decide = [&](int r) {
    const int32_t b = boundary_[r];
    boundary_[r] = 0;
    if (cand_[r] < 0) return;
    const int c = rfind(cand_[r]);
    if (c == r) return;
    if (10 * contact_[r] < 9 * b) return;
    if (4 * reg[r].cur_size > reg[c].cur_size) return;
    if (reg[r].anchor >= 0 && reg[c].anchor >= 0) return;
    // Tiny holes merge whatever their disparity (block matching is least
    // reliable on periodic texture, where holes are most common).
    const bool tiny = reg[r].cur_size <= tiny_hole;
    if (!tiny && dcount_[r] > 0 && dcount_[c] > 0 && std::fabs(dsum_[r] / dcount_[r] - dsum_[c] / dcount_[c]) > 1.0)
      return;
    runite(r, c);
  };
  const int pixels = eyes_ * n;
  for (int k = 0; k < nr; ++k) {
    const int start = runs[k], len = (k + 1 < nr ? runs[k + 1] : pixels) - start;
    const int ci = comp[start];
    for (int t = 0; t < len; ++t) {
      const int r = rfind(ci);
      if (boundary_[r] == 0) break;  // decided; so is the rest of the run
      decide(r);
    }
  }
}

// Level 3: shading-invariant grouping of salient regions. Light and dark
// parts of one surface (its texture, its shading) share a chroma direction
// (hue) while their brightness differs; two salient regions that touch, are
// both clearly coloured, and point the same way in the chroma plane (within
// about 32 degrees) are one object. Grey or dull regions are left to the
// colour segmentation. This may join two objects of the past: the larger one
// keeps its id. Regions are compared by their running means, updated as they
// merge, in a fixed scan order.
void VolumeSegmenter::merge_shading() {
  const int R = regions_;
  Region* reg = reg_.data();
  // The colour sums per region were taken by merge_enclosed; fold those of
  // regions it joined into their roots.
  for (int c = 0; c < R; ++c) dcount_[c] = scount_[c];
  for (int c = 0; c < R; ++c) {
    const int r = rfind(c);
    if (r == c) continue;
    sy_[r] += sy_[c], su_[r] += su_[c], sv_[r] += sv_[c], ss_[r] += ss_[c], dcount_[r] += dcount_[c];
  }
  const double min_sal = 255.0 * s_.shading_min_saliency;
  const double cos_max = s_.shading_cos;
  const double min_chroma = s_.shading_min_chroma;
  auto qualifies = [&](int r) {
    const double c = dcount_[r];
    if (c <= 0 || ss_[r] < min_sal * c) return false;
    const double u = su_[r] / c, v = sv_[r] / c, y = sy_[r] / c;
    return std::sqrt(u * u + v * v) >= min_chroma * (y - 16 + 16);
  };
  const int32_t* pairs = pairs_.data();
  for (int k = 0; k < pairs_used_; k += 2) {
    const int r = rfind(pairs[k]), q = rfind(pairs[k + 1]);
    if (r == q || !qualifies(r) || !qualifies(q)) continue;
    const double dot = su_[r] * su_[q] + sv_[r] * sv_[q];
    const double nr = std::sqrt(su_[r] * su_[r] + sv_[r] * sv_[r]), nq = std::sqrt(su_[q] * su_[q] + sv_[q] * sv_[q]);
    if (dot < cos_max * nr * nq) continue;
    const double yr = sy_[r], ur = su_[r], vr = sv_[r], sr = ss_[r];
    const int32_t cr = dcount_[r];
    const int keep_anchor = reg[r].total_size >= reg[q].total_size ? reg[r].anchor : reg[q].anchor;
    const int root = runite(r, q), other = root == r ? q : r;
    if (other == q) {
      sy_[root] += sy_[q], su_[root] += su_[q], sv_[root] += sv_[q], ss_[root] += ss_[q], dcount_[root] += dcount_[q];
    } else {
      sy_[root] += yr, su_[root] += ur, sv_[root] += vr, ss_[root] += sr, dcount_[root] += cr;
    }
    reg[root].anchor = keep_anchor >= 0 ? keep_anchor : reg[root].anchor;
  }
}

}  // namespace sr::analysis
