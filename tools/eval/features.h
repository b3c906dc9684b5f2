#pragma once
// What the evaluation measures on a source without ground truth: feature
// trajectories (a small pyramidal Lucas-Kanade tracker on the left eye),
// left-right correspondences (a block matcher with a left-right check) and a
// texture saliency proxy. All on 8-bit luma of one stored eye, in stored
// pixels (the caller converts to display pixels). Not real-time code.
#include <cstdint>
#include <vector>

#include "tools/eval/metrics.h"

namespace sr::eval {

struct Gray {
  int width = 0, height = 0;
  std::vector<float> v;  // row-major luma
  float at(int x, int y) const { return v[static_cast<std::size_t>(y) * width + x]; }
  // Bilinear, clamped at the border; (x, y) in pixel-centre coordinates
  // (pixel i's centre is i).
  float sample(double x, double y) const;
};

// Shi-Tomasi corners: the min eigenvalue of the 7x7 structure tensor, at
// least `quality` of the best, `min_distance` apart, the `max_count` best.
// Points are pixel centres (x + 0.5, y + 0.5).
std::vector<Point> detect_corners(const Gray& g, int max_count, double quality, double min_distance);

// Pyramidal Lucas-Kanade (3 levels, 15x15 window, forward-backward check of
// 1 px): tracks `points` from `a` to `b`; `ok[i]` false where lost.
void track_points(const Gray& a, const Gray& b, const std::vector<Point>& points, std::vector<Point>* out,
                  std::vector<bool>* ok);

// Matches `p` of the left eye in the right eye: 11x11 SAD over horizontal
// offsets [-W/32, W/5] and vertical [-2, 2], sub-pixel in x, kept only if
// matching back from the right lands within 1 px. Returns false if no match.
bool match_right(const Gray& left, const Gray& right, Point p, Point* q);

// Texture saliency proxy: Sobel magnitude box-filtered over 9x9; the pixels
// at or above the 75th percentile get weight 1, the rest 0.
std::vector<float> texture_saliency(const Gray& g);

}  // namespace sr::eval
