#pragma once
// The warp of one eye of one frame, as a mesh: the interface between the
// methods (which only produce meshes) and the renderer (which only consumes
// them), and what --export-warp writes.
//
// Coordinates are continuous display pixels of the eye (ALGORITHM.md,
// clarification 9: a half-width eye is displayed at twice its stored width):
// the eye spans [0, W] x [0, H] and pixel i covers [i, i+1), its centre at
// i + 0.5. `source` holds the vertices on the source eye; `output` holds the
// same vertices in the warped frame. The picture shown is the critical
// region `crop` of the warped frame: output pixel (u, v) is the warped point
// (crop.x + u + 0.5, crop.y + v + 0.5). Vertex (c, r) is at index
// r * (cols + 1) + c.
#include <vector>

#include "platform/geometry.h"

namespace sr {

struct Vec2f {
  float x = 0, y = 0;
  bool operator==(const Vec2f&) const = default;
};

struct CropWindow {
  float x = 0, y = 0;  // top-left of the critical region in warped coordinates
  int width = 0, height = 0;  // the per-eye output display size
};

struct WarpMesh {
  int cols = 0, rows = 0;        // cells; (cols + 1) x (rows + 1) vertices
  std::vector<Vec2f> source;     // source eye display pixels
  std::vector<Vec2f> output;     // warped frame display pixels
  CropWindow crop;

  // Sizes both vertex arrays (only at open).
  void allocate(int grid_cols, int grid_rows) {
    cols = grid_cols;
    rows = grid_rows;
    source.assign(static_cast<std::size_t>(cols + 1) * (rows + 1), Vec2f{});
    output.assign(source.size(), Vec2f{});
  }
  int vertex_index(int c, int r) const { return r * (cols + 1) + c; }
};

// Default grid: cells of about 20 px at 640x360, so about 32x18 cells per eye
// at any resolution (ALGORITHM.md, Defaults). At least one cell per axis.
void default_grid(Size eye_display, int* cols, int* rows);

// Writes a regular grid over the source eye into mesh.source.
void set_regular_source_grid(Size source_display, WarpMesh* mesh);

}  // namespace sr
