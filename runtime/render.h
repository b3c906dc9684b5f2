#pragma once
// Renders one eye through its warp mesh. Every method goes through here: a
// method only produces meshes.
//
// This is the plain reference renderer: each warped quad is split into two
// triangles along its (c,r)-(c+1,r+1) diagonal and rasterised in output
// pixels (pixel centres, top-left fill rule, so a pixel on a shared edge is
// drawn exactly once); inside a triangle the source position is the affine
// (barycentric) interpolation of the vertices' source positions, and the
// source is sampled bilinearly with edge clamping. Luma and both chroma
// planes are rendered; chroma sample j is centred at luma position 2j + 1.
// Output pixels no triangle covers keep their value (the caller fills
// black first) and are counted as uncovered.
#include <cstdint>
#include <vector>

#include "runtime/image.h"
#include "runtime/mesh.h"

namespace sr {

struct RenderStats {
  int64_t uncovered_pixels = 0;  // luma pixels of the output no quad covered
};

// `source`: the eye in stored pixels, `source_display` its display size.
// `out`: allocated at the stored output eye size; `mesh.crop` gives the
// display size of the output eye. Stored and display sizes differ only for
// half layouts; the renderer scales between them.
void render_mesh_reference(const Image420& source, Size source_display, const WarpMesh& mesh,
                           Image420& out, RenderStats* stats);

}  // namespace sr

namespace sr {

// Test and debugging aid: how many triangles of `mesh` claim each sample of
// plane `plane` (0 = luma, 1 = chroma) of an output of stored size
// `out_stored`, computed by the very rasteriser render_mesh_reference uses.
// Row-major, Image420::plane_width(out_stored.width, plane) samples a row.
// A valid mesh gives 1 inside its warped area and 0 outside. Allocates; not
// for the frame loop.
std::vector<int> render_coverage_count(const WarpMesh& mesh, Size out_stored, int plane);

}  // namespace sr
