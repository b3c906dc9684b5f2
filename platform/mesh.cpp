#include "platform/mesh.h"

#include <algorithm>
#include <cmath>

namespace sr {

void default_grid(Size eye_display, int* cols, int* rows) {
  // 20 px cells at 640x360 are 32x18 = 576 cells; keep that many square cells
  // at any size and aspect: cell = sqrt(W * H / 576).
  const double cell = std::sqrt(static_cast<double>(eye_display.width) * eye_display.height / 576.0);
  *cols = std::max(1, static_cast<int>(std::lround(eye_display.width / cell)));
  *rows = std::max(1, static_cast<int>(std::lround(eye_display.height / cell)));
}

void set_regular_source_grid(Size source_display, WarpMesh* mesh) {
  for (int r = 0; r <= mesh->rows; ++r)
    for (int c = 0; c <= mesh->cols; ++c)
      mesh->source[mesh->vertex_index(c, r)] =
          Vec2f{static_cast<float>(static_cast<double>(source_display.width) * c / mesh->cols),
                static_cast<float>(static_cast<double>(source_display.height) * r / mesh->rows)};
}

}  // namespace sr
