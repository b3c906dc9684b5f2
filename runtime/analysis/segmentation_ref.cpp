#include "runtime/analysis/segmentation_ref.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>

namespace sr::analysis {

namespace {
// Edge weights are integers in quarter levels of 8-bit YUV (and saliency);
// larger distances saturate at the last bin.
constexpr int kWeightBins = 4096;
}  // namespace

void ReferenceVolumeSegmenter::open(const SegmenterSettings& settings) {
  s_ = settings;
  n_ = s_.width * s_.height;
  eyes_ = s_.stereo ? 2 : 1;
  const std::size_t pixels = static_cast<std::size_t>(eyes_) * n_;
  const std::size_t nodes = 2 * pixels;  // pixels + at most one anchor per pixel
  parent_.assign(nodes, 0), cur_size_.assign(nodes, 0), anchor_.assign(nodes, -1), total_size_.assign(nodes, 0);
  int_.assign(nodes, 0), int_prev_.assign(nodes, 0), thr_.assign(nodes, 0);
  const std::size_t edges = static_cast<std::size_t>(n_) * (s_.stereo ? 7 : 3);
  e_.assign(edges, 0), sorted_.assign(edges, 0);
  root_.assign(pixels, 0);
  ew_.assign(edges, 0), sw_.assign(edges, 0);
  bucket_.assign(kWeightBins + 1, 0);
  for (int e = 0; e < 2; ++e) {
    labels_[e].assign(e < eyes_ ? n_ : 0, 0);
    prev_labels_[e].assign(e < eyes_ ? n_ : 0, 0);
    for (int p = 0; p < kFeatures; ++p) prev_feat_[e][p].allocate(e < eyes_ ? s_.width : 0, e < eyes_ ? s_.height : 0);
  }
  comp_of_root_.assign(nodes, -1);
  boundary_.assign(nodes, 0), vote_.assign(nodes, 0), cand_.assign(nodes, -1), contact_.assign(nodes, 0);
  dsum_.assign(nodes, 0.0), dcount_.assign(nodes, 0);
  sy_.assign(nodes, 0.0), su_.assign(nodes, 0.0), sv_.assign(nodes, 0.0), ss_.assign(nodes, 0.0);
  ids_.assign(pixels, 0), prev_ids_.assign(pixels, 0), prev_of_.assign(pixels, -1);
  comp_size_.assign(pixels, 0), prev_size_.assign(pixels, 0);
  comp_int_.assign(pixels, 0), prev_int_.assign(pixels, 0);
  reset();
}

void ReferenceVolumeSegmenter::reset() {
  have_prev_ = false;
  prev_count_ = 0;
}

int ReferenceVolumeSegmenter::find(int a) {
  // Path halving: iterative, no recursion depth to worry about.
  while (parent_[a] != a) {
    parent_[a] = parent_[parent_[a]];
    a = parent_[a];
  }
  return a;
}

void ReferenceVolumeSegmenter::unite(int ra, int rb, uint16_t w, bool post) {
  if (total_size_[ra] < total_size_[rb] || (total_size_[ra] == total_size_[rb] && rb < ra)) std::swap(ra, rb);
  parent_[rb] = ra;
  total_size_[ra] += total_size_[rb];
  cur_size_[ra] += cur_size_[rb];
  if (anchor_[ra] < 0) anchor_[ra] = anchor_[rb];
  uint16_t in = std::max(int_[ra], int_[rb]);
  // FH: edges arrive in increasing weight, so the merging edge is the
  // largest of the new component's minimum spanning tree. The size pass is
  // not evidence of similarity and leaves the internal difference alone.
  if (!post) in = std::max(in, w);
  int_[ra] = in;
  int_prev_[ra] = std::max(int_prev_[ra], int_prev_[rb]);
  thr_[ra] = static_cast<float>(std::max(int_[ra], int_prev_[ra])) +
             4.0f * s_.k / static_cast<float>(std::max(1, total_size_[ra]));
}

void ReferenceVolumeSegmenter::run(const Plane8* const left[kFeatures], const Plane8* const right[kFeatures], const PlaneF* disparity,
                          float gx, float gy) {
  const int w = s_.width, h = s_.height, n = n_;
  const int pixels = eyes_ * n;
  const uint8_t* f[2][kFeatures];
  const uint8_t* pf[2][kFeatures];
  for (int p = 0; p < kFeatures; ++p) {
    f[0][p] = left[p]->px.data();
    f[1][p] = eyes_ == 2 ? right[p]->px.data() : nullptr;
    pf[0][p] = prev_feat_[0][p].px.data();
    pf[1][p] = eyes_ == 2 ? prev_feat_[1][p].px.data() : nullptr;
  }
  int E = 0;
  auto add = [&](int a, int b, int wt) {
    e_[E] = (static_cast<int64_t>(a) << 32) | static_cast<uint32_t>(b);
    ew_[E] = static_cast<uint16_t>(std::min(wt, kWeightBins - 1));
    ++E;
  };
  // Spatial edges.
  for (int e = 0; e < eyes_; ++e) {
    const int base = e * n;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const int i = y * w + x;
        if (x + 1 < w) add(base + i, base + i + 1, dist(f[e], i, f[e], i + 1));
        if (y + 1 < h) add(base + i, base + i + w, dist(f[e], i, f[e], i + w));
      }
  }
  // Stereo edges: the best of three candidates around the coarse disparity
  // (the disparity comes from a half-resolution matcher, so +-1 px).
  if (eyes_ == 2 && disparity != nullptr) {
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const int i = y * w + x;
        const int xr0 = static_cast<int>(std::lround(static_cast<float>(x) - disparity->px[i]));
        int best = -1, bw = 0;
        for (int xr = xr0 - 1; xr <= xr0 + 1; ++xr) {
          if (xr < 0 || xr >= w) continue;
          const int d = dist(f[0], i, f[1], y * w + xr);
          if (best < 0 || d < bw) best = y * w + xr, bw = d;
        }
        if (best >= 0) add(i, n + best, bw);
      }
  }
  // Temporal edges to the previous frame's objects (anchors), along the
  // global motion, the best of five candidates (objects move on their own
  // by a pixel or so per frame at this resolution).
  if (have_prev_) {
    const int ox = static_cast<int>(std::lround(gx)), oy = static_cast<int>(std::lround(gy));
    static constexpr int kDx[5] = {0, -1, 1, 0, 0}, kDy[5] = {0, 0, 0, -1, 1};
    for (int e = 0; e < eyes_; ++e) {
      const int base = e * n;
      const int32_t* pl = prev_labels_[e].data();
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const int i = y * w + x;
          int best = -1, bw = 0;
          for (int c = 0; c < 5; ++c) {
            const int px = x - ox + kDx[c], py = y - oy + kDy[c];
            if (px < 0 || py < 0 || px >= w || py >= h) continue;
            const int j = py * w + px;
            const int d = dist(f[e], i, pf[e], j);
            if (best < 0 || d < bw) best = j, bw = d;
          }
          if (best >= 0) add(base + i, pixels + pl[best], bw);
        }
    }
  }
  edges_ = E;
  // Counting sort by weight; ties keep generation order (deterministic).
  std::fill(bucket_.begin(), bucket_.end(), 0);
  for (int i = 0; i < E; ++i) ++bucket_[ew_[i] + 1];
  for (int b = 0; b < kWeightBins; ++b) bucket_[b + 1] += bucket_[b];
  for (int i = 0; i < E; ++i) {
    const int pos = bucket_[ew_[i]]++;
    sorted_[pos] = e_[i], sw_[pos] = ew_[i];
  }

  // Union-find initial state.
  const float k4 = 4.0f * s_.k;
  for (int i = 0; i < pixels; ++i) {
    parent_[i] = i, cur_size_[i] = 1, total_size_[i] = 1, anchor_[i] = -1, int_[i] = 0, int_prev_[i] = 0;
    thr_[i] = k4;
  }
  const int anchors = have_prev_ ? prev_count_ : 0;
  for (int j = 0; j < anchors; ++j) {
    const int a = pixels + j;
    parent_[a] = a, cur_size_[a] = 0, total_size_[a] = std::max(1, prev_size_[j]), anchor_[a] = j;
    int_[a] = 0, int_prev_[a] = prev_int_[j];
    thr_[a] = static_cast<float>(int_prev_[a]) + k4 / static_cast<float>(total_size_[a]);
  }
  // FH merging.
  for (int i = 0; i < E; ++i) {
    const int ra = find(static_cast<int>(sorted_[i] >> 32)), rb = find(static_cast<int>(sorted_[i] & 0xffffffff));
    if (ra == rb) continue;
    if (anchor_[ra] >= 0 && anchor_[rb] >= 0) continue;  // two objects of the past stay apart
    const float wt = static_cast<float>(sw_[i]);
    if (wt <= thr_[ra] && wt <= thr_[rb]) unite(ra, rb, sw_[i], false);
  }
  // Small components join their lightest neighbour. A lone anchor (no pixel
  // of this frame) is not small: it is an object that may have left.
  const int min_size = s_.min_size;
  for (int i = 0; i < E; ++i) {
    const int ra = find(static_cast<int>(sorted_[i] >> 32)), rb = find(static_cast<int>(sorted_[i] & 0xffffffff));
    if (ra == rb) continue;
    if (anchor_[ra] >= 0 && anchor_[rb] >= 0) continue;
    const bool small_a = cur_size_[ra] > 0 && cur_size_[ra] < min_size;
    const bool small_b = cur_size_[rb] > 0 && cur_size_[rb] < min_size;
    if (small_a || small_b) unite(ra, rb, sw_[i], true);
  }

  for (int i = 0; i < pixels; ++i) root_[i] = find(i);
  merge_enclosed(disparity);
  merge_shading(f);

  // Compact labels, in pixel order (left eye first): deterministic ids.
  count_ = 0;
  for (int e = 0; e < eyes_; ++e) {
    int32_t* lab = labels_[e].data();
    for (int i = 0; i < n; ++i) {
      const int r = find(e * n + i);
      int c = comp_of_root_[r];
      if (c < 0) {
        c = count_++;
        comp_of_root_[r] = c;
        const int a = anchor_[r];
        ids_[c] = a >= 0 ? prev_ids_[a] : next_id_++;
        prev_of_[c] = a;
        comp_size_[c] = cur_size_[r];
        comp_int_[c] = int_[r];
      }
      lab[i] = c;
    }
  }
  for (int e = 0; e < eyes_; ++e)
    for (int i = 0; i < n; ++i) comp_of_root_[find(e * n + i)] = -1;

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
void ReferenceVolumeSegmenter::merge_enclosed(const PlaneF* disparity) {
  const int w = s_.width, h = s_.height, n = n_;
  const int nodes = eyes_ * n + (have_prev_ ? prev_count_ : 0);
  for (int i = 0; i < nodes; ++i) boundary_[i] = 0, vote_[i] = 0, cand_[i] = -1, contact_[i] = 0;
  for (int i = 0; i < nodes; ++i) dsum_[i] = 0, dcount_[i] = 0;
  auto vote = [&](int r, int other) {
    ++boundary_[r];
    if (vote_[r] == 0) cand_[r] = other, vote_[r] = 1;
    else vote_[r] += cand_[r] == other ? 1 : -1;
  };
  for (int pass = 0; pass < 2; ++pass)
    for (int e = 0; e < eyes_; ++e)
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const int i = e * n + y * w + x;
          const int r = find(root_[i]);
          if (pass == 0) {
            if (x == 0 || y == 0 || x == w - 1 || y == h - 1) ++boundary_[r];
            if (e == 0 && disparity) dsum_[r] += disparity->px[y * w + x], ++dcount_[r];
          }
          const int nb[2] = {x + 1 < w ? i + 1 : -1, y + 1 < h ? i + w : -1};
          for (int k = 0; k < 2; ++k) {
            if (nb[k] < 0) continue;
            const int q = find(root_[nb[k]]);
            if (q == r) continue;
            if (pass == 0) {
              vote(r, q), vote(q, r);
            } else {
              contact_[r] += cand_[r] == q ? 1 : 0;
              contact_[q] += cand_[q] == r ? 1 : 0;
            }
          }
        }
  const int tiny_hole = static_cast<int>(s_.tiny_hole_fraction * eyes_ * n);
  for (int e = 0; e < eyes_; ++e)
    for (int i = e * n; i < (e + 1) * n; ++i) {
      const int r = find(root_[i]);
      if (boundary_[r] == 0) continue;  // seen
      const int32_t b = boundary_[r];
      boundary_[r] = 0;
      if (cand_[r] < 0) continue;
      const int c = find(cand_[r]);
      if (c == r) continue;
      if (10 * contact_[r] < 9 * b) continue;
      if (4 * cur_size_[r] > cur_size_[c]) continue;
      if (anchor_[r] >= 0 && anchor_[c] >= 0) continue;
      // Tiny holes merge whatever their disparity (block matching is least
      // reliable on periodic texture, where holes are most common).
      const bool tiny = cur_size_[r] <= tiny_hole;
      if (!tiny && dcount_[r] > 0 && dcount_[c] > 0 &&
          std::fabs(dsum_[r] / dcount_[r] - dsum_[c] / dcount_[c]) > 1.0) continue;
      unite(r, c, 0, true);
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
void ReferenceVolumeSegmenter::merge_shading(const uint8_t* const f[2][kFeatures]) {
  const int w = s_.width, h = s_.height, n = n_;
  const int nodes = eyes_ * n + (have_prev_ ? prev_count_ : 0);
  for (int i = 0; i < nodes; ++i) sy_[i] = su_[i] = sv_[i] = ss_[i] = 0, dcount_[i] = 0;
  for (int e = 0; e < eyes_; ++e)
    for (int i = 0; i < n; ++i) {
      const int r = find(root_[e * n + i]);
      sy_[r] += f[e][0][i], su_[r] += f[e][1][i] - 128, sv_[r] += f[e][2][i] - 128, ss_[r] += f[e][3][i];
      ++dcount_[r];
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
  for (int e = 0; e < eyes_; ++e)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const int i = e * n + y * w + x;
        const int nb[2] = {x + 1 < w ? i + 1 : -1, y + 1 < h ? i + w : -1};
        for (int k = 0; k < 2; ++k) {
          if (nb[k] < 0) continue;
          const int r = find(root_[i]), q = find(root_[nb[k]]);
          if (r == q || !qualifies(r) || !qualifies(q)) continue;
          const double dot = su_[r] * su_[q] + sv_[r] * sv_[q];
          const double nr = std::sqrt(su_[r] * su_[r] + sv_[r] * sv_[r]), nq = std::sqrt(su_[q] * su_[q] + sv_[q] * sv_[q]);
          if (dot < cos_max * nr * nq) continue;
          const double yr = sy_[r], ur = su_[r], vr = sv_[r], sr = ss_[r];
          const int32_t cr = dcount_[r];
          const int keep_anchor = total_size_[r] >= total_size_[q] ? anchor_[r] : anchor_[q];
          unite(r, q, 0, true);
          const int root = find(r), other = root == r ? q : r;
          if (other == q) {
            sy_[root] += sy_[q], su_[root] += su_[q], sv_[root] += sv_[q], ss_[root] += ss_[q], dcount_[root] += dcount_[q];
          } else {
            sy_[root] += yr, su_[root] += ur, sv_[root] += vr, ss_[root] += sr, dcount_[root] += cr;
          }
          anchor_[root] = keep_anchor >= 0 ? keep_anchor : anchor_[root];
        }
      }
}

}  // namespace sr::analysis
