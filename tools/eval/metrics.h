#pragma once
// The evaluation's metrics (docs/EVAL.md), computed from the exported warps
// (docs/WARP_FORMAT.md) and from feature points / correspondences on the
// source. Everything is per eye, in display pixels: source points in source
// eye pixels, mapped points in output eye pixels (pixel i spans [i, i+1)).
//
// Thread safety: plain functions on values. Not used in any frame loop, so
// they allocate freely.
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "platform/mesh.h"
#include "platform/status.h"

namespace sr::eval {

struct Point {
  double x = 0, y = 0;
};

// Source -> output of one mesh: inverts the piecewise-affine mapping. The
// point is located in a triangle of mesh.source (cells split along the
// diagonal (c, r)-(c+1, r+1), as the renderer does), the same barycentric
// weights are applied to mesh.output, then the crop origin is subtracted.
// nullopt when the point lies in no source triangle (outside the source).
std::optional<Point> map_to_output(const WarpMesh& mesh, Point source);

// Index of the source triangle that contains `p` (2 * cell + 0 for the
// lower-left triangle (c,r),(c,r+1),(c+1,r+1), + 1 for the upper-right
// (c,r),(c+1,r+1),(c+1,r)), or -1.
int locate_triangle(const WarpMesh& mesh, Point p);
// The 2x2 Jacobian [a b; c d] of triangle `t`'s affine map source -> warped.
void triangle_jacobian(const WarpMesh& mesh, int t, double jac[4]);
// 1 - s_min / s_max of a 2x2 matrix (its singular values): 0 for a
// similarity (rotation and uniform scale), 1 - 0.75 = 0.25 for a 0.75
// squeeze of one axis, 1 for a degenerate map.
double similarity_departure(const double jac[4]);

// Pearson correlation of two equally long samples; nullopt when either has
// no variance or they are empty.
std::optional<double> correlation(const std::vector<double>& a, const std::vector<double>& b);

// A feature trajectory: one point per frame where it is seen, in order.
struct Trajectory {
  std::vector<int> frames;         // frame indices, increasing
  std::vector<Point> source;       // position on the source eye
  std::vector<Point> mapped;       // the same point mapped to the output
  // Optional: per node, the Jacobian [a b; c d] of the warp at the source
  // point (source -> output); jitter() carries the source motion through it.
  std::vector<std::array<double, 4>> jacobian;
};

// CCef_T (Section IV): correlation between the offsets of all points from
// their trajectory's mean, before and after (x and y offsets pooled in one
// sample). Trajectories of one point carry no offset and are skipped.
std::optional<double> ccef_t(const std::vector<Trajectory>& trajectories);
// Jitter: mean over interior nodes of consecutive frames of |p~(t+1) -
// 2 p~(t) + p~(t-1)| of the mapped points, minus the mean of |J(t) (p(t+1) -
// 2 p(t) + p(t-1))|, the source's second difference carried into output
// pixels by the warp's local Jacobian J at p(t) (when the trajectory has
// them; else diag(scale_x, scale_y) = W'/W, H'/H). 0 for any warp that stays
// the same affine map over time; > 0 when the warp itself shakes the points.
// nullopt without any interior node.
std::optional<double> jitter(const std::vector<Trajectory>& trajectories, double scale_x, double scale_y);

// A left-right correspondence before and after.
struct Correspondence {
  Point left, right;                 // source eyes
  Point left_out, right_out;         // mapped through each eye's mesh
  // dy'/dy of the left eye's warp at `left` (its triangle's Jacobian d);
  // < 0: use vertical_disparity()'s scale_y.
  double local_scale_y = -1;
};
// CCef_D: correlation of x_left - x_right before and after.
std::optional<double> ccef_d(const std::vector<Correspondence>& c);
struct VerticalDisparity {
  double max = 0, mean = 0;
};
// |(yL' - yR') - (yL - yR) * s| over the correspondences, output pixels,
// with s = local_scale_y when set, else scale_y (H'/H): only the vertical
// disparity the method adds counts, not the rig's own, rescaled.
VerticalDisparity vertical_disparity(const std::vector<Correspondence>& c, double scale_y);

// Accumulates shape distortion and salient content kept over salient pixels.
struct SalientAccumulator {
  double distortion_sum = 0;   // sum of similarity_departure over salient pixels
  double weight = 0;           // salient pixels (or significance) seen
  double kept = 0;             // of those, mapped inside the output
  std::optional<double> shape_distortion() const;
  std::optional<double> salient_kept() const;
};
// Adds the salient pixels of one eye: `weights` (W*H, row-major, 0 = not
// salient) over the source eye of `source_size`. A pixel counts through its
// centre: the triangle holding it gives its distortion, and it is kept when
// its mapped centre lies inside [0, W'] x [0, H'].
void accumulate_salient(const WarpMesh& mesh, Size source_size, const std::vector<float>& weights,
                        SalientAccumulator* acc);

// The significance the warp protects as per-pixel weights (the
// salient set of `salient_kept` and `shape_distortion` on clips without
// truth). `quad_significance` is an export's "significance" (cols x rows
// quads, row-major, w in [0.1, 1], Eq. 1); each pixel of a source eye of
// `size` (display pixels) takes (w - 0.1) / 0.9 of the quad holding its
// centre on the regular grid (platform/mesh.h set_regular_source_grid, the
// analysis's grid), clamped to [0, 1]: 0 for the floor (content no object
// claims), 1 for the most significant. Empty when every quad is at the floor
// (a degenerate significance gives no weight: the caller skips the frame).
std::vector<float> significance_weights(const std::vector<float>& quad_significance, int cols, int rows,
                                        Size size);

// One frame of an exported warp file.
struct WarpFrame {
  int64_t frame = 0, pts = 0;
  std::vector<WarpMesh> eyes;     // in file order
  std::vector<int> source_eye;    // which source eye each shows
  // Per eye in file order: the optional "significance" (cols*rows), empty
  // when the method wrote none (the baselines).
  std::vector<std::vector<float>> significance;
  const WarpMesh* eye_for_source(int source) const;
  // nullptr when the eye is absent or has no significance.
  const std::vector<float>* significance_for_source(int source) const;
};
struct WarpFile {
  std::string method;
  Size source_eye, output_eye;
  std::vector<WarpFrame> frames;
};
Status load_warp_file(const std::string& path, WarpFile* out);

}  // namespace sr::eval
