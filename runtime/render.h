#pragma once
// Renders one eye through its warp mesh. Every method goes through here: a
// method only produces meshes.
//
// The algorithm (docs/RENDER.md): each warped quad is split into two
// triangles along its (c,r)-(c+1,r+1) diagonal and rasterised in output
// pixels (pixel centres, top-left fill rule, so a pixel on a shared edge is
// drawn exactly once); inside a triangle the source position is the affine
// interpolation of the vertices' source positions. The source is filtered by
// an area-correct box prefilter: each output sample is the average of the
// piecewise-constant source over the box its footprint spans (at least one
// source sample per axis), which is bilinear interpolation where the warp
// enlarges and an area average where it shrinks, so fine texture neither
// aliases nor shimmers as the mesh moves. Taps beyond the source repeat its
// edge. Luma and both chroma planes are rendered; chroma sample j is
// centred at luma position 2j + 1. Output pixels no triangle covers keep
// their value (the caller fills black first) and are counted as uncovered.
//
// Two implementations of exactly this algorithm: render_mesh_reference, the
// plain one (a per-pixel loop, kept obviously correct), and render_mesh, the
// fast one (span walking and a row stream, AVX-512 or AVX2 when the CPU has
// it; held as a Renderer in the frame loop), which gives the same bits
// (tests/test_render_fast.cpp compares them on random meshes and images).
// Both are deterministic and reentrant; the reference and Renderer::render
// never allocate. Different eyes may render on different threads.
#include <cstdint>
#include <vector>

#include "platform/image.h"
#include "platform/mesh.h"
#include "platform/status.h"

namespace sr {

struct RenderStats {
  int64_t uncovered_pixels = 0;  // luma pixels of the output no quad covered
};

// `source`: the eye in stored pixels, `source_display` its display size.
// `out`: allocated at the stored output eye size; `mesh.crop` gives the
// display size of the output eye. Stored and display sizes differ only for
// half layouts; the renderer scales between them. An invalid mesh or empty
// image draws nothing (every pixel uncovered).
void render_mesh_reference(const Image420& source, Size source_display, const WarpMesh& mesh,
                           Image420& out, RenderStats* stats);

// The fast renderer: same contract and same output bits as
// render_mesh_reference. Allocates its scratch (a few row buffers) on each
// call: a convenience for tests and tools; the frame loop holds a Renderer.
// Triangles whose filter box exceeds 4 taps per axis (a shrink by more than
// 3) or whose source coordinates leave +-16384 px take a slower scalar path
// (same bits).
void render_mesh(const Image420& source, Size source_display, const WarpMesh& mesh, Image420& out,
                 RenderStats* stats);

// The renderer of one eye as a pipeline stage: sizes checked and scratch
// allocated once at open(), nothing allocated per frame. The prefilter needs
// no prefiltered planes (the box weights are computed per sample from the
// source itself); the scratch is the fast path's row stream: with the
// AVX2 kernels 4 int32 per sample of one luma and one chroma row (35 KB
// for 1440 px); with the AVX-512 kernels a byte per sample of those rows
// and a 2 KB table, and 64 bytes per source row of each plane for the edge
// columns (138 KB for 1080 rows). Not thread safe per object; hold one per
// eye.
class Renderer {
 public:
  // Stored sizes (pixels) of the source eye and of the output eye.
  // kInvalidArgument for an empty or too large (> 16384 px) size.
  Status open(Size source_stored, Size output_stored);
  // Renders `source` (source_stored, displayed at `source_display`) through
  // `mesh` into `out` (output_stored), like render_mesh. kInvalidArgument
  // when the images do not have the opened sizes, kInternal before open();
  // `out` is then untouched.
  Status render(const Image420& source, Size source_display, const WarpMesh& mesh, Image420& out,
                RenderStats* stats);
  // Frees the scratch.
  void close() {
    open_ = false;
    scratch_ = {};
  }
  bool is_open() const { return open_; }
  std::size_t scratch_bytes() const { return scratch_.size() * sizeof(int32_t); }

 private:
  Size source_stored_, output_stored_;
  bool open_ = false;
  std::vector<int32_t> scratch_;
};

}  // namespace sr

namespace sr {

// Test and debugging aid: how many triangles of `mesh` claim each sample of
// plane `plane` (0 = luma, 1 = chroma) of an output of stored size
// `out_stored`, computed by the very rasteriser render_mesh_reference uses.
// Row-major, Image420::plane_width(out_stored.width, plane) samples a row.
// A valid mesh gives 1 inside its warped area and 0 outside. Allocates; not
// for the frame loop.
std::vector<int> render_coverage_count(const WarpMesh& mesh, Size out_stored, int plane);

// Test aid: render_mesh with its vector kernels disabled (the portable
// path it takes on a CPU without AVX2). Same bits as render_mesh.
void render_mesh_portable(const Image420& source, Size source_display, const WarpMesh& mesh, Image420& out,
                          RenderStats* stats);

}  // namespace sr
