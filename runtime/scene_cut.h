#pragma once
// Scene-cut detection on the left eye, so that each scene is solved on its
// own (ALGORITHM.md, clarification 7: a cut empties the window).
//
// Per frame: a 64x36 luma thumbnail (area means) and a 32-bin histogram of
// luma and of each chroma plane. A cut is declared between t-1 and t when
//   the histogram distance (half the L1 distance of the normalised
//   histograms, averaged over Y, U and V; in [0, 1]) exceeds kHistogramCut,
//   or it exceeds kHistogramSoft and the mean absolute thumbnail
//   difference exceeds kThumbnailCut code values,
// and, in both cases, the thumbnail difference is at least kAdaptiveRatio
// times the median of the last 8 differences (so steady fast motion does
// not fire on every frame). On the synthetic clips, cuts measure a histogram
// distance of 0.32 to 0.83 and a thumbnail difference of 15 to 55; frames
// inside a scene (pans up to 8 px per frame) at most 0.03 and 3.3.
// Thumbnails are blind to a few pixels of camera
// pan at any input size: 64 columns of a 640-px eye are 10 px each.
#include <array>
#include <cstdint>

#include "runtime/image.h"

namespace sr {

class SceneCutDetector {
 public:
  static constexpr int kThumbWidth = 64, kThumbHeight = 36, kBins = 32, kHistory = 8;
  static constexpr double kHistogramCut = 0.3;
  static constexpr double kHistogramSoft = 0.1;
  static constexpr double kThumbnailCut = 10.0;
  static constexpr double kAdaptiveRatio = 3.0;

  // Forgets the previous frame (the next frame starts a scene).
  void reset();
  // True when `frame` starts a new scene (never for the first frame).
  bool push(const Image420& frame);
  // The measures of the last push (for tests and stats).
  double last_histogram_distance() const { return histogram_distance_; }
  double last_thumbnail_difference() const { return thumbnail_difference_; }

  // What push() measures of a frame: compute() is the fast one (column sums
  // per band of rows, four interleaved histograms), compute_reference() the
  // plain loops; the same numbers (tests/test_scene_cut.cpp).
  struct Signature {
    std::array<uint8_t, kThumbWidth * kThumbHeight> thumb{};
    std::array<std::array<uint32_t, kBins>, 3> histogram{};
    uint32_t samples[3] = {0, 0, 0};
  };
  static void compute(const Image420& frame, Signature* out);
  static void compute_reference(const Image420& frame, Signature* out);

 private:
  Signature signatures_[2];
  int current_ = 0;
  bool have_previous_ = false;
  std::array<double, kHistory> history_{};
  int history_count_ = 0, history_next_ = 0;
  double histogram_distance_ = 0, thumbnail_difference_ = 0;
};

}  // namespace sr
