#pragma once
// Scene-cut detection on the left eye, so that each scene is solved on its
// own (ALGORITHM.md, clarification 7: a cut empties the window).
//
// Input: the left eye as the significance analyser has already scaled it
// (SignificanceAnalyzer::prepare: Y, U and V area-averaged to the analysis
// size, 320x180 for a 16:9 eye), so the detector reads ~58 k pixels a plane
// instead of the full-resolution frame (at 1080p sbs that was 4.2% of a
// floating run's CPU, against 0.4% now: perf).
// Per frame: a 64x36 luma thumbnail (area means) and a 32-bin histogram of
// luma and of each chroma plane (every pixel). A cut is declared between t-1
// and t when
//   the histogram distance (half the L1 distance of the normalised
//   histograms, averaged over Y, U and V; in [0, 1]) exceeds kHistogramCut,
//   or it exceeds kHistogramSoft and the mean absolute thumbnail
//   difference exceeds kThumbnailCut code values,
// and, in both cases, the thumbnail difference is at least kAdaptiveRatio
// times the median of the last 8 differences (so steady fast motion does
// not fire on every frame). Measured on these analysis-size planes
// (tests/test_scene_cut.cpp, MeasuredRanges): over the synthetic clips with
// cuts (seeds 101-116, 320x180), cuts give a histogram distance of 0.195 to
// 0.797 and a thumbnail difference of 12.3 to 56.3; frames inside those
// scenes at most 0.022 and 3.5, and the fast pans (640x360, up to 8 px per
// frame) at most 0.010 and 4.4. The cuts under kHistogramCut (the lowest,
// 0.195 with 18.9) fire by the soft test. On the seeds 1-8 the thresholds
// were chosen on: cuts 0.323-0.830 and 14.6-54.6, inside at most 0.020 and
// 3.3. A full-resolution signature measured nearly the
// same (seeds 101-116: 0.197-0.803 and 12.3-56.3, inside 0.033 and 3.5;
// seeds 1-8: 0.321-0.829 and 14.6-54.6), and made the same decision on
// every frame of those clips and of 640x360, 1280x720 and 1920x1080 (sbs,
// sbs-half, tab-half) clips with cuts: the thresholds did not need to
// change.
// Thumbnails are blind to a few pixels of camera pan at any input size: 64
// columns of a 320-px analysis eye are 5 px each.
#include <array>
#include <cstddef>
#include <cstdint>

namespace sr {

// Three 8-bit planes of one size (Y, U, V at the analysis size: chroma
// scaled to the luma's size), rows `stride[p]` bytes apart.
struct CutPlanes {
  const uint8_t* data[3] = {nullptr, nullptr, nullptr};
  std::ptrdiff_t stride[3] = {0, 0, 0};
  int width = 0, height = 0;
};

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
  bool push(const CutPlanes& frame);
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
  static void compute(const CutPlanes& frame, Signature* out);
  static void compute_reference(const CutPlanes& frame, Signature* out);

 private:
  Signature signatures_[2];
  int current_ = 0;
  bool have_previous_ = false;
  std::array<double, kHistory> history_{};
  int history_count_ = 0, history_next_ = 0;
  double histogram_distance_ = 0, thumbnail_difference_ = 0;
};

}  // namespace sr
