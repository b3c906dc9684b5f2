#pragma once
// The interface between the significance stage (runtime/analysis/) and the
// warp solver (solver/): what the warp must know about one frame of one eye,
// expressed on the warp grid. The analysis fills it; the solver reads it.
//
// Grid: `cols` x `rows` cells over the source eye in display pixels (see
// platform/mesh.h for coordinates), (cols+1) x (rows+1) vertices, vertex
// (c, r) at index r * (cols + 1) + c, quad (c, r) at index r * cols + c.
#include <cstdint>
#include <limits>
#include <vector>

namespace sr {

// Eq. 8 with lambda = infinity: the boundary vertex lies inside the ellipse of
// significant content and is held at the crop edge as a hard constraint
// (eliminated from the unknowns by the solver, ALGORITHM.md clarification 2).
inline constexpr float kHardBoundary = std::numeric_limits<float>::infinity();

struct GridSpec {
  int cols = 0, rows = 0;
  int source_width = 0, source_height = 0;  // the source eye, display pixels
  int vertex_count() const { return (cols + 1) * (rows + 1); }
  int quad_count() const { return cols * rows; }
};

struct GridSignificance {
  // Eq. 8 weights lambda of the boundary vertices, >= 0 (kHardBoundary for a
  // hard one). left/right: rows+1 vertices, top to bottom; top/bottom: cols+1
  // vertices, left to right. The solver uses the pair on the shrunk axis
  // (left/right for a narrower target, top/bottom for a wider one) and fixes
  // the other pair (Section III-B: "we fix the boundary vertices at the top
  // and bottom for horizontal resizing").
  std::vector<float> left, right, top, bottom;
  // Per quad: the volumetric object that covers most of it (-1: none) and
  // that object's enhanced significance w in [0.1, 1] (Eq. 1). Object ids
  // are the same in both eyes and persist across frames of a scene.
  std::vector<int32_t> quad_object;
  std::vector<float> quad_significance;
  // Clarification 10: the significance is nearly uniform or significant
  // objects fill the frame; the method falls back to linear for the window.
  bool degenerate = false;

  void allocate(const GridSpec& grid) {
    left.assign(grid.rows + 1, 1.0f);
    right.assign(grid.rows + 1, 1.0f);
    top.assign(grid.cols + 1, 1.0f);
    bottom.assign(grid.cols + 1, 1.0f);
    quad_object.assign(grid.quad_count(), -1);
    quad_significance.assign(grid.quad_count(), 0.1f);
    degenerate = false;
  }
};

}  // namespace sr
