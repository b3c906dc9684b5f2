#pragma once
// Synthetic GridSignificance for tests, benchmarks and --solver-check on
// synthetic clips: elliptical objects moving at constant velocity, the right
// eye shifted by a disparity, boundary weights from Eq. 8 as ALGORITHM.md
// clarification 1 reads it. Not the significance stage (runtime/analysis/):
// a stand-in with the same output shape.
#include <cstdint>
#include <vector>

#include "solver/grid_significance.h"

namespace sr {

struct SyntheticObject {
  double cx = 0, cy = 0;  // centre at frame 0, source display pixels
  double rx = 0, ry = 0;  // semi-axes
  double vx = 0, vy = 0;  // pixels per frame
  float w = 1;            // enhanced significance, [0.1, 1]
  int32_t id = 1;
};

struct SyntheticScene {
  GridSpec grid;
  std::vector<SyntheticObject> objects;  // earlier objects cover later ones
  float background_w = 0.1f;
  int32_t background_id = 0;  // -1: quads outside every object have no object
  double disparity = 4;       // right eye content shifted left by this many px
  bool hard_inside_ellipse = true;
};

// Eq. 8 (clarification 1): (c + kappa/d)^(kappa/d), c = 2.7, kappa = 60, d in
// pixels of the frame scaled to 640x360; +inf (kHardBoundary) when the result
// overflows a float.
float synthetic_boundary_weight(double d_640);

// Fills `out` (allocated for scene.grid or allocated here) for frame `frame`,
// eye `eye` (0 left, 1 right).
void make_synthetic_significance(const SyntheticScene& scene, int frame, int eye, GridSignificance* out);

// A seeded random scene: n objects of w in [0.1, 1], radii 5-20% of the frame.
SyntheticScene random_synthetic_scene(const GridSpec& grid, uint32_t seed, int n_objects);

}  // namespace sr
