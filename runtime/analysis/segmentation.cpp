#include "runtime/analysis/segmentation.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>

namespace sr::analysis {

namespace {
// Edge weights are integers in quarter levels of 8-bit YUV (and saliency);
// larger distances saturate at the last bin.
constexpr int kWeightBins = 4096;
constexpr int32_t kNoCandidate = std::numeric_limits<int32_t>::max();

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
SR_ROW_DIST_CLONES void row_dist(const uint8_t* const a[kFeatures], int ia, const uint8_t* const b[kFeatures], int ib, int len, int lq,
              int sq, int32_t* out) {
  const uint8_t *a0 = a[0] + ia, *a1 = a[1] + ia, *a2 = a[2] + ia, *a3 = a[3] + ia;
  const uint8_t *b0 = b[0] + ib, *b1 = b[1] + ib, *b2 = b[2] + ib, *b3 = b[3] + ib;
  for (int k = 0; k < len; ++k)
    out[k] = lq * std::abs(a0[k] - b0[k]) + 4 * (std::abs(a1[k] - b1[k]) + std::abs(a2[k] - b2[k])) +
             sq * std::abs(a3[k] - b3[k]);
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
}  // namespace

void VolumeSegmenter::open(const SegmenterSettings& settings) {
  s_ = settings;
  n_ = s_.width * s_.height;
  eyes_ = s_.stereo ? 2 : 1;
  const std::size_t pixels = static_cast<std::size_t>(eyes_) * n_;
  const std::size_t nodes = 2 * pixels;  // pixels + at most one anchor per pixel
  parent_.assign(nodes, 0);
  node_.assign(nodes, Node{-1, 0.0f, 0});
  cur_size_.assign(nodes, 0), int_.assign(nodes, 0), int_prev_.assign(nodes, 0);
  w_right_.assign(pixels, -1), w_down_.assign(pixels, -1), w_time_.assign(pixels, -1), to_time_.assign(pixels, 0);
  w_stereo_.assign(n_, -1), to_stereo_.assign(n_, 0);
  best_w_.assign(s_.width, 0), best_j_.assign(s_.width, 0), packed_.assign(s_.width, 0), xr0_.assign(s_.width, 0);
  const std::size_t edges = static_cast<std::size_t>(n_) * (s_.stereo ? 7 : 3);
  sorted_.assign(edges, 0);
  bucket_.assign(kWeightBins + 1, 0);
  hist_.assign(4 * (kWeightBins + 1), 0);
  small_.assign(nodes, 0);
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
  nd[ra].total_size += nd[rb].total_size;
  cur_size_[ra] += cur_size_[rb];
  if (nd[ra].anchor < 0) nd[ra].anchor = nd[rb].anchor;
  uint16_t in = std::max(int_[ra], int_[rb]);
  // FH: edges arrive in increasing weight, so the merging edge is the
  // largest of the new component's minimum spanning tree. The size pass is
  // not evidence of similarity and leaves the internal difference alone.
  if (!post) in = std::max(in, w);
  int_[ra] = in;
  int_prev_[ra] = std::max(int_prev_[ra], int_prev_[rb]);
  nd[ra].thr = static_cast<float>(std::max(int_[ra], int_prev_[ra])) +
               4.0f * s_.k / static_cast<float>(std::max(1, nd[ra].total_size));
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
  constexpr int32_t kMaxW = kWeightBins - 1;
  // Spatial edges.
  for (int e = 0; e < eyes_; ++e) {
    const int base = e * n;
    for (int y = 0; y < h; ++y) {
      int32_t* wr = w_right_.data() + base + y * w;
      int32_t* wd = w_down_.data() + base + y * w;
      row_dist(f[e], y * w, f[e], y * w + 1, w - 1, lq, sq, wr);
      wr[w - 1] = -1;
      if (y + 1 < h) row_dist(f[e], y * w, f[e], y * w + w, w, lq, sq, wd);
      else std::fill(wd, wd + w, -1);
      for (int x = 0; x < w; ++x) wr[x] = std::min(wr[x], kMaxW), wd[x] = std::min(wd[x], kMaxW);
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
      stereo_row(f[0], y * w, pr, disparity->px.data() + y * w, w, lq, sq, xr0_.data(), bw, bx);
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
          int32_t* tmp = w_time_.data() + base + y * w;  // scratch: rewritten below
          row_dist(f[e], y * w + x0, pf[e], py * w + x0 + dx, x1 - x0, lq, sq, tmp);
          const int jbase = py * w + dx;
          for (int x = x0; x < x1; ++x) {
            const int32_t d = tmp[x - x0];
            const bool lt = d < bw[x];
            bw[x] = lt ? d : bw[x];
            bj[x] = lt ? jbase + x : bj[x];
          }
        }
        int32_t* wt = w_time_.data() + base + y * w;
        int32_t* to = to_time_.data() + base + y * w;
        for (int x = 0; x < w; ++x) {
          const bool ok = bw[x] != kNoCandidate;
          wt[x] = ok ? std::min(bw[x], kMaxW) : -1;
          to[x] = ok ? pixels + pl[bj[x]] : 0;
        }
      }
    }
  }
  // Counting sort by weight. Most weights repeat (flat areas): four
  // interleaved histograms keep the increments from waiting on each other.
  int32_t* bucket = bucket_.data();
  int32_t* hist = hist_.data();
  std::fill(hist_.begin(), hist_.end(), 0);
  const int32_t* wr = w_right_.data();
  const int32_t* wd = w_down_.data();
  const int32_t* ws = w_stereo_.data();
  const int32_t* wt = w_time_.data();
  constexpr int kH = kWeightBins + 1;
  auto count = [&](const int32_t* v, int len) {
    int i = 0;
    for (; i + 4 <= len; i += 4) {
      hist[v[i] + 1] += 1, hist[kH + v[i + 1] + 1] += 1, hist[2 * kH + v[i + 2] + 1] += 1, hist[3 * kH + v[i + 3] + 1] += 1;
    }
    for (; i < len; ++i) hist[v[i] + 1] += 1;
  };
  count(wr, pixels), count(wd, pixels);
  if (stereo) count(ws, n);
  if (have_prev_) count(wt, pixels);
  for (int b = 0; b < kH; ++b) bucket[b] = hist[b] + hist[kH + b] + hist[2 * kH + b] + hist[3 * kH + b];
  // bucket[0] collected the absent edges (weight -1): drop them.
  bucket[0] = 0;
  for (int b = 0; b < kWeightBins; ++b) bucket[b + 1] += bucket[b];
  // Now bucket[b] is where weight b starts; after the scatter it is where
  // weight b ends.
  uint64_t* out = sorted_.data();
  for (int i = 0; i < pixels; ++i) {
    if (wr[i] >= 0) out[bucket[wr[i]]++] = pack(i, i + 1);
    if (wd[i] >= 0) out[bucket[wd[i]]++] = pack(i, i + w);
  }
  if (stereo)
    for (int i = 0; i < n; ++i)
      if (ws[i] >= 0) out[bucket[ws[i]]++] = pack(i, to_stereo_[i]);
  if (have_prev_)
    for (int i = 0; i < pixels; ++i)
      if (wt[i] >= 0) out[bucket[wt[i]]++] = pack(i, to_time_[i]);
  edges_ = bucket[kWeightBins - 1];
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
  build_edges(f, pf, disparity, gx, gy);
  const int E = edges_;

  // Union-find initial state.
  const float k4 = 4.0f * s_.k;
  Node* nd = node_.data();
  for (int i = 0; i < pixels; ++i) {
    parent_[i] = i;
    nd[i] = Node{-1, k4, 1};
    cur_size_[i] = 1, int_[i] = 0, int_prev_[i] = 0;
  }
  const int anchors = have_prev_ ? prev_count_ : 0;
  for (int j = 0; j < anchors; ++j) {
    const int a = pixels + j;
    const int32_t total = std::max(1, prev_size_[j]);
    cur_size_[a] = 0, int_[a] = 0, int_prev_[a] = prev_int_[j];
    parent_[a] = a;
    nd[a] = Node{j, static_cast<float>(int_prev_[a]) + k4 / static_cast<float>(total), total};
  }
  // FH merging, bucket by bucket (the weight is the bucket's).
  const uint64_t* sorted = sorted_.data();
  for (int b = 0, lo = 0; b < kWeightBins; ++b) {
    const int hi = bucket_[b];
    const float wt = static_cast<float>(b);
    for (int i = lo; i < hi; ++i) {
      // Edges of one weight jump across the frame: ask for the nodes ahead.
      if (i + 16 < E) {
        __builtin_prefetch(&parent_[sorted[i + 16] & 0xffffffffu]);
        __builtin_prefetch(&parent_[sorted[i + 16] >> 32]);
      }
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
  for (int i = 0; i < nodes; ++i) {
    const int r = find(i);
    parent_[i] = r;
    small[i] = cur_size_[r] < min_size;
  }
  for (int i = 0; i < E; ++i) {
    const int a = static_cast<int>(sorted[i] & 0xffffffffu), b = static_cast<int>(sorted[i] >> 32);
    if (!small[a] && !small[b]) continue;
    const int ra = find(a), rb = find(b);
    if (ra == rb) continue;
    if (nd[ra].anchor >= 0 && nd[rb].anchor >= 0) continue;
    const bool small_a = cur_size_[ra] > 0 && cur_size_[ra] < min_size;
    const bool small_b = cur_size_[rb] > 0 && cur_size_[rb] < min_size;
    if (small_a || small_b) unite(ra, rb, 0, true);
  }

  // Compact regions, in pixel order: the region passes work on a few hundred
  // entries instead of every node.
  regions_ = 0;
  for (int i = 0; i < pixels; ++i) {
    const int r = find(i);
    int c = compact_of_[r];
    if (c < 0) {
      c = regions_++;
      compact_of_[r] = c;
      reg_[c] = Region{c, nd[r].anchor, nd[r].total_size, cur_size_[r], r, int_[r], int_prev_[r]};
    }
    comp0_[i] = c;
  }
  for (int c = 0; c < regions_; ++c) compact_of_[reg_[c].node] = -1;
  merge_enclosed(disparity, f);
  merge_shading();

  // Compact labels, in pixel order (left eye first): deterministic ids.
  count_ = 0;
  for (int e = 0; e < eyes_; ++e) {
    int32_t* lab = labels_[e].data();
    for (int i = 0; i < n; ++i) {
      const int r = rfind(comp0_[e * n + i]);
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
      lab[i] = c;
    }
  }
  std::fill(comp_of_root_.begin(), comp_of_root_.begin() + regions_, -1);

  // This frame becomes the previous one.
  for (int e = 0; e < eyes_; ++e) {
    std::memcpy(prev_labels_[e].data(), labels_[e].data(), sizeof(int32_t) * n);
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
  // One pass over the pixels: the votes, the border and disparity counts,
  // the colour sums of merge_shading (integers: exact in any order), and the
  // list of neighbouring pixel pairs in two regions, in scan order (the
  // second vote pass and merge_shading only look at those).
  int32_t* pairs = pairs_.data();
  int np = 0;
  // The sums of a run of pixels of one region stay in registers: the
  // disparity sum (float into double: order matters) continues the stored
  // one in the same order; the colour sums are integers, exact in any
  // grouping.
  int cur = -1;
  double dsum = 0;
  int64_t cy = 0, cu = 0, cv = 0, cs = 0;
  int32_t dcnt = 0, scnt = 0;
  auto flush = [&]() {
    if (cur < 0) return;
    dsum_[cur] = dsum, dcount_[cur] += dcnt, scount_[cur] += scnt;
    sy_[cur] += static_cast<double>(cy), su_[cur] += static_cast<double>(cu), sv_[cur] += static_cast<double>(cv),
        ss_[cur] += static_cast<double>(cs);
  };
  for (int e = 0; e < eyes_; ++e) {
    const bool with_disp = e == 0 && disparity;
    const float* disp = with_disp ? disparity->px.data() : nullptr;
    const uint8_t *f0 = f[e][0], *f1 = f[e][1], *f2 = f[e][2], *f3 = f[e][3];
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const int i = e * n + y * w + x;
        const int r = comp[i];
        const int pi = y * w + x;
        if (r != cur) {
          flush();
          cur = r, dsum = dsum_[r], dcnt = 0, scnt = 0, cy = cu = cv = cs = 0;
        }
        if (x == 0 || y == 0 || x == w - 1 || y == h - 1) ++boundary_[r];
        if (with_disp) dsum += disp[pi], ++dcnt;
        cy += f0[pi], cu += f1[pi] - 128, cv += f2[pi] - 128, cs += f3[pi];
        ++scnt;
        if (x + 1 < w && comp[i + 1] != r) vote(r, comp[i + 1]), vote(comp[i + 1], r), pairs[np++] = r, pairs[np++] = comp[i + 1];
        if (y + 1 < h && comp[i + w] != r) vote(r, comp[i + w]), vote(comp[i + w], r), pairs[np++] = r, pairs[np++] = comp[i + w];
      }
  }
  flush();
  pairs_used_ = np;
  for (int k = 0; k < np; k += 2) {
    const int r = pairs[k], q = pairs[k + 1];
    contact_[r] += cand_[r] == q ? 1 : 0;
    contact_[q] += cand_[q] == r ? 1 : 0;
  }
  const int tiny_hole = static_cast<int>(s_.tiny_hole_fraction * eyes_ * n);
  for (int e = 0; e < eyes_; ++e)
    for (int i = e * n; i < (e + 1) * n; ++i) {
      const int r = rfind(comp[i]);
      if (boundary_[r] == 0) continue;  // seen
      const int32_t b = boundary_[r];
      boundary_[r] = 0;
      if (cand_[r] < 0) continue;
      const int c = rfind(cand_[r]);
      if (c == r) continue;
      if (10 * contact_[r] < 9 * b) continue;
      if (4 * reg[r].cur_size > reg[c].cur_size) continue;
      if (reg[r].anchor >= 0 && reg[c].anchor >= 0) continue;
      // Tiny holes merge whatever their disparity (block matching is least
      // reliable on periodic texture, where holes are most common).
      const bool tiny = reg[r].cur_size <= tiny_hole;
      if (!tiny && dcount_[r] > 0 && dcount_[c] > 0 &&
          std::fabs(dsum_[r] / dcount_[r] - dsum_[c] / dcount_[c]) > 1.0) continue;
      runite(r, c);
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
