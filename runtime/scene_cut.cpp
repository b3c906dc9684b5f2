#include "runtime/scene_cut.h"

#include <algorithm>
#include <cstdlib>

namespace sr {

void SceneCutDetector::reset() {
  have_previous_ = false;
  history_count_ = 0;
  history_next_ = 0;
}

// The same sums as compute_reference(), faster: a thumbnail tile is ~5
// pixels wide, so per-tile loops are mostly loop overhead, and a histogram
// bin hit twice in a row (flat areas: most of a frame) waits for its own
// store. Here each band of rows (one thumbnail row) is summed into
// per-column totals by one contiguous loop per row (vectorised), then each
// tile adds its columns; the histograms count into four copies, pixel i
// into copy i % 4, added after. Integer sums: the same numbers in any
// order.
void SceneCutDetector::compute(const CutPlanes& frame, Signature* out) {
  constexpr int kMaxColumns = 4096;  // wider planes take the plain loops
  const int w = frame.width, h = frame.height;
  if (w > kMaxColumns) {
    compute_reference(frame, out);
    return;
  }
  uint32_t column[kMaxColumns];
  for (int ty = 0; ty < kThumbHeight; ++ty) {
    const int y0 = ty * h / kThumbHeight, y1 = std::max(y0 + 1, (ty + 1) * h / kThumbHeight);
    std::fill_n(column, w, 0u);
    for (int y = y0; y < y1; ++y) {
      const uint8_t* row = frame.data[0] + y * frame.stride[0];
      for (int x = 0; x < w; ++x) column[x] += row[x];
    }
    for (int tx = 0; tx < kThumbWidth; ++tx) {
      const int x0 = tx * w / kThumbWidth, x1 = std::max(x0 + 1, (tx + 1) * w / kThumbWidth);
      uint64_t sum = 0;
      for (int x = x0; x < x1; ++x) sum += column[x];
      const uint64_t n = static_cast<uint64_t>(y1 - y0) * (x1 - x0);
      out->thumb[ty * kThumbWidth + tx] = static_cast<uint8_t>((sum + n / 2) / n);
    }
  }
  for (int p = 0; p < 3; ++p) {
    uint32_t copies[4][kBins] = {};
    for (int y = 0; y < h; ++y) {
      const uint8_t* row = frame.data[p] + y * frame.stride[p];
      int x = 0;
      for (; x + 3 < w; x += 4) {
        ++copies[0][row[x] >> 3];
        ++copies[1][row[x + 1] >> 3];
        ++copies[2][row[x + 2] >> 3];
        ++copies[3][row[x + 3] >> 3];
      }
      for (; x < w; ++x) ++copies[0][row[x] >> 3];
    }
    out->samples[p] = 0;
    for (int b = 0; b < kBins; ++b) {
      out->histogram[p][b] = copies[0][b] + copies[1][b] + copies[2][b] + copies[3][b];
      out->samples[p] += out->histogram[p][b];
    }
  }
}

void SceneCutDetector::compute_reference(const CutPlanes& frame, Signature* out) {
  // Thumbnail: the mean of each of 64x36 rectangles of the luma plane (their
  // edges at floor(i * W / 64), at least one pixel); integer sums in a fixed
  // order.
  const int w = frame.width, h = frame.height;
  for (int ty = 0; ty < kThumbHeight; ++ty) {
    const int y0 = ty * h / kThumbHeight, y1 = std::max(y0 + 1, (ty + 1) * h / kThumbHeight);
    for (int tx = 0; tx < kThumbWidth; ++tx) {
      const int x0 = tx * w / kThumbWidth, x1 = std::max(x0 + 1, (tx + 1) * w / kThumbWidth);
      uint64_t sum = 0;
      for (int y = y0; y < y1; ++y) {
        const uint8_t* row = frame.data[0] + y * frame.stride[0];
        for (int x = x0; x < x1; ++x) sum += row[x];
      }
      const uint64_t n = static_cast<uint64_t>(y1 - y0) * (x1 - x0);
      out->thumb[ty * kThumbWidth + tx] = static_cast<uint8_t>((sum + n / 2) / n);
    }
  }
  // Histograms of every pixel of each plane (they are small).
  for (int p = 0; p < 3; ++p) {
    out->histogram[p].fill(0);
    out->samples[p] = 0;
    for (int y = 0; y < h; ++y) {
      const uint8_t* row = frame.data[p] + y * frame.stride[p];
      for (int x = 0; x < w; ++x) ++out->histogram[p][row[x] >> 3];
    }
    for (uint32_t c : out->histogram[p]) out->samples[p] += c;
  }
}

bool SceneCutDetector::push(const CutPlanes& frame) {
  const int previous = current_;
  current_ ^= 1;
  Signature& now = signatures_[current_];
  compute(frame, &now);
  if (!have_previous_) {
    have_previous_ = true;
    histogram_distance_ = thumbnail_difference_ = 0;
    return false;
  }
  const Signature& before = signatures_[previous];
  double hist = 0;
  for (int p = 0; p < 3; ++p) {
    double l1 = 0;
    for (int b = 0; b < kBins; ++b)
      l1 += std::abs(static_cast<double>(now.histogram[p][b]) / now.samples[p] -
                     static_cast<double>(before.histogram[p][b]) / before.samples[p]);
    hist += 0.5 * l1;
  }
  hist /= 3;
  int64_t diff_sum = 0;
  for (int i = 0; i < kThumbWidth * kThumbHeight; ++i) diff_sum += std::abs(now.thumb[i] - before.thumb[i]);
  const double diff = static_cast<double>(diff_sum) / (kThumbWidth * kThumbHeight);
  histogram_distance_ = hist;
  thumbnail_difference_ = diff;

  // Median of the recent differences (of frames inside the scene).
  double median = 0;
  if (history_count_ > 0) {
    // Insertion sort of at most kHistory values.
    double sorted[kHistory];
    for (int i = 0; i < history_count_; ++i) {
      int j = i;
      for (; j > 0 && sorted[j - 1] > history_[i]; --j) sorted[j] = sorted[j - 1];
      sorted[j] = history_[i];
    }
    median = sorted[history_count_ / 2];
  }
  const bool sudden = diff >= kAdaptiveRatio * median;
  const bool cut = sudden && (hist > kHistogramCut || (hist > kHistogramSoft && diff > kThumbnailCut));
  if (cut) {
    history_count_ = 0;
    history_next_ = 0;
  } else {
    history_[history_next_] = diff;
    history_next_ = (history_next_ + 1) % kHistory;
    history_count_ = std::min(history_count_ + 1, kHistory);
  }
  return cut;
}

}  // namespace sr
