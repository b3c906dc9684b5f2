#pragma once
// REFERENCE (plain, unoptimised) version of VolumeSegmenter, kept to check the
// fast one bit for bit (tests/test_analysis_kernels.cpp). Same contract.
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "runtime/analysis/kernels.h"
#include "runtime/analysis/segmentation.h"

namespace sr::analysis {

class ReferenceVolumeSegmenter {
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
  int find(int a);
  void unite(int ra, int rb, uint16_t w, bool post);
  void merge_enclosed(const PlaneF* disparity);
  void merge_shading(const uint8_t* const f[2][kFeatures]);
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
  std::vector<int32_t> parent_, cur_size_, anchor_;
  std::vector<int32_t> total_size_;
  std::vector<uint16_t> int_;      // max merge weight within this frame
  std::vector<uint16_t> int_prev_; // anchors: the object's internal difference last frame
  std::vector<float> thr_;

  // Edges, then sorted by weight.
  std::vector<int64_t> e_, sorted_;  // (a << 32 | b), in generation / weight order
  std::vector<uint16_t> ew_, sw_;
  std::vector<int32_t> root_;  // pixel -> root after the FH passes
  std::vector<int32_t> bucket_;
  int edges_ = 0;

  std::vector<int32_t> labels_[2], prev_labels_[2];
  Plane8 prev_feat_[2][kFeatures];
  std::vector<int32_t> comp_of_root_;
  std::vector<int32_t> boundary_, vote_, cand_, contact_, dcount_;
  std::vector<double> dsum_, sy_, su_, sv_, ss_;
  int count_ = 0, prev_count_ = 0;
  std::vector<int32_t> ids_, prev_ids_, prev_of_, comp_size_, prev_size_;
  std::vector<uint16_t> comp_int_, prev_int_;
};

}  // namespace sr::analysis
