#pragma once
// Streaming volumetric segmentation (Section III-A; Grundmann et al.'s
// graph-based video segmentation, which applies Felzenszwalb-Huttenlocher to
// the space-time volume), internal to runtime/analysis/.
//
// One graph per frame holds the pixels of the left AND the right frame
// (interleaved, as the paper does) plus one "anchor" node per volumetric
// object of the previous frame. Edges:
//   spatial   4-neighbours within each eye;
//   stereo    left (x, y) to right (x - d, y), d from the coarse disparity;
//   temporal  each pixel to the anchor of the object its motion-compensated
//             position had in the previous frame (global camera motion).
// Edges are sorted by colour distance (counting sort: linear) and merged in
// FH order: two components merge when the edge is no heavier than either's
// internal difference plus k / size. Two components holding different
// anchors never merge, so an object keeps its id for as long as pixels keep
// linking to it, and both eyes share it because the stereo edges put their
// pixels in one component. A last pass merges components smaller than
// min_size into their lightest neighbour (FH's post-processing).
//
// Memory: open() sizes everything; run() does not allocate.
//
// ReferenceVolumeSegmenter (segmentation_ref.h) is the plain version of the
// same algorithm; tests/test_analysis_kernels.cpp checks both give the same
// labels and ids on random input.
#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "runtime/analysis/kernels.h"
#include "platform/huge_pages.h"

namespace sr::analysis {

// Feature planes per pixel: blurred Y, U, V and the pixel saliency (0..255).
inline constexpr int kFeatures = 4;

struct SegmenterSettings {
  int width = 0, height = 0;  // analysis resolution of one eye
  bool stereo = true;
  float k = 400;              // FH scale, in distance units x pixels
  int min_size = 24;          // pixels (both eyes together)
  double tiny_hole_fraction = 0.003;  // enclosed regions up to this share of an eye merge regardless of depth
  // Shading-invariant merge of salient regions (merge_shading).
  double shading_min_saliency = 0.2;  // mean saliency of both regions
  double shading_cos = 0.85;          // cos of the largest chroma-direction difference (~32 deg)
  double shading_min_chroma = 0.3;    // chroma / (luma - 16 + 16): clearly coloured
  int saliency_weight_q = 0;  // saliency counts like one chroma axis
  int luma_weight_q = 2;      // distance = (luma_weight_q |dY| + 4 (|dU| + |dV|)) / 4
};

class VolumeSegmenter {
 public:
  void open(const SegmenterSettings& settings);
  // Forget the previous frame: the next run() starts new objects.
  void reset();
  // features[eye][plane]: blurred Y, U, V and saliency of each eye (right ignored when
  // mono). disparity: left-eye disparity, analysis pixels (x_left - x_right).
  // (gx, gy): global motion from the previous frame, analysis pixels.
  void run(const Plane8* const left[kFeatures], const Plane8* const right[kFeatures], const PlaneF* disparity, float gx,
           float gy);

  // Results of the last run(). labels(eye): compact component index per
  // pixel in [0, count()).
  const int32_t* labels(int eye) const { return labels_[eye].data(); }
  int count() const { return count_; }
  int32_t id(int component) const { return ids_[component]; }
  // Index of the component in the previous run() that this one continues
  // (-1: a new object).
  int32_t previous(int component) const { return prev_of_[component]; }
  int64_t next_id() const { return next_id_; }

 private:
  // Union-find: parent_ alone (a dense int32 array that stays in cache: the
  // lookups walk it), and everything the FH pass reads and writes of the
  // two roots of an edge in one aligned 16-byte record (one cache line per
  // root). The pixels of this frame in a component are not stored: a
  // component holds at most one anchor (two never merge), so they are
  // total_size minus that anchor's past size (cur_size()).
  struct alignas(16) Node {
    int32_t anchor;      // previous-frame object held (-1: none)
    float thr;           // max(in, in_prev) + 4k / total_size: FH's merge threshold
    int32_t total_size;  // pixels of this frame plus the anchor's past size
    uint16_t in;         // max merge weight within this frame
    uint16_t in_prev;    // anchors: the object's internal difference last frame
  };
  static_assert(sizeof(Node) == 16, "one Node per 16 bytes");
  // Pixels of this frame in union-find root r.
  int32_t cur_size(int r) const {
    const Node& nr = node_[r];
    return nr.total_size - (nr.anchor >= 0 ? std::max<int32_t>(1, prev_size_[nr.anchor]) : 0);
  }
  // The same state for the region passes, per compact component.
  struct Region {
    int32_t parent, anchor, total_size, cur_size, node;  // node: union-find index, breaks size ties
    uint16_t in, in_prev;
  };
  int find(int a);
  void unite(int ra, int rb, uint16_t w, bool post);
  int rfind(int a);
  int runite(int ra, int rb);
  void build_edges(const uint8_t* const f[2][kFeatures], const uint8_t* const pf[2][kFeatures], const PlaneF* disparity,
                   float gx, float gy);
  void merge_enclosed(const PlaneF* disparity, const uint8_t* const f[2][kFeatures]);
  void merge_shading();
  int dist(const uint8_t* const a[kFeatures], int ia, const uint8_t* const b[kFeatures], int ib) const {
    int d = s_.luma_weight_q * std::abs(a[0][ia] - b[0][ib]) + 4 * (std::abs(a[1][ia] - b[1][ib]) + std::abs(a[2][ia] - b[2][ib]));
    if (s_.saliency_weight_q != 0) d += s_.saliency_weight_q * std::abs(a[3][ia] - b[3][ib]);
    return d;
  }

  SegmenterSettings s_;
  int n_ = 0;           // pixels per eye
  int eyes_ = 2;
  bool have_prev_ = false;
  int32_t next_id_ = 1;

  // Union-find over [0, eyes * n) pixels + [eyes * n, eyes * n + prev_count) anchors.
  HugePageVector<int32_t> parent_;
  HugePageVector<Node> node_;

  // Edge weights per kind, then the edges sorted by weight (counting sort;
  // bucket_[b] .. bucket_[b + 1] hold weight b). An edge is (a, b) packed a | b << 32.
  HugePageVector<int32_t> w_right_, w_down_, w_stereo_, w_time_;  // -1: no edge
  HugePageVector<int32_t> to_stereo_, to_time_;                   // the other end (node)
  HugePageVector<int32_t> best_w_, best_j_;                       // row scratch of the candidate search
  HugePageVector<uint32_t> packed_;                               // row scratch: right-eye features, one word per pixel
  HugePageVector<int32_t> xr0_;                                   // row scratch: x - d, rounded
  HugePageVector<uint64_t> sorted_;
  HugePageVector<int32_t> bucket_, hist_;  // hist_: one histogram per weight array and eye (absent edges count in bin 0)
  HugePageVector<int32_t> cursor_;         // per edge stream and weight: the next position in sorted_
  HugePageVector<uint8_t> small_;  // per node: its FH component is below min_size
  // The edges of the small-component pass (those touching a small node),
  // collected from the weight arrays in generation order with their weights,
  // then sorted by weight into sorted_ (free after the FH pass).
  HugePageVector<uint64_t> small_edges_;
  HugePageVector<uint16_t> small_w_;
  int edges_ = 0;
  bool edges_stereo_ = false, edges_time_ = false;  // which kinds the last build_edges made

  // Compact components after the FH passes (pixel order of first appearance).
  HugePageVector<int32_t> comp0_;        // pixel -> compact component
  HugePageVector<int32_t> compact_of_;   // union-find root -> compact component (-1: none)
  HugePageVector<Region> reg_;
  int regions_ = 0;
  HugePageVector<int32_t> pairs_, scount_;  // neighbouring pixels in two regions (r, q, ...); pixels per region
  HugePageVector<int32_t> run_start_;       // merge_enclosed: first pixel of each run of one region (scan order)
  int runs_ = 0;
  int pairs_used_ = 0;

  HugePageVector<int32_t> labels_[2], prev_labels_[2];
  Plane8 prev_feat_[2][kFeatures];
  HugePageVector<int32_t> comp_of_root_;
  HugePageVector<int32_t> boundary_, vote_, cand_, contact_, dcount_;
  HugePageVector<double> dsum_, sy_, su_, sv_, ss_;
  int count_ = 0, prev_count_ = 0;
  HugePageVector<int32_t> ids_, prev_ids_, prev_of_, comp_size_, prev_size_;
  HugePageVector<uint16_t> comp_int_, prev_int_;
};

}  // namespace sr::analysis
