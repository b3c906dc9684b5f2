// Reference renderer throughput: one stereo frame pair (two eyes) of
// 1920x1080 retargeted to 1440x1080 with the linear baseline mesh.
#include <benchmark/benchmark.h>

#include <random>

#include "runtime/image.h"
#include "runtime/mesh.h"
#include "runtime/methods.h"
#include "runtime/render.h"

namespace sr {
namespace {

void BM_RenderReferenceLinearPair1080p(benchmark::State& state) {
  const Size source_size{1920, 1080}, target{1440, 1080};
  std::mt19937 rng(1);
  Image420 eyes[2], out[2];
  for (Image420& eye : eyes) {
    eye.allocate(source_size.width, source_size.height);
    for (int p = 0; p < Image420::kPlanes; ++p)
      for (int r = 0; r < eye.plane_height(p); ++r)
        for (int c = 0; c < eye.plane_width(p); ++c) eye.row(p, r)[c] = static_cast<uint8_t>(rng());
  }
  for (Image420& o : out) o.allocate(target.width, target.height);
  int cols, rows;
  default_grid(source_size, &cols, &rows);
  WarpMesh mesh;
  mesh.allocate(cols, rows);
  make_baseline_mesh(Method::kLinear, source_size, target, &mesh);
  RenderStats stats;
  for (auto _ : state) {
    for (int e = 0; e < 2; ++e) {
      render_mesh_reference(eyes[e], source_size, mesh, out[e], &stats);
      benchmark::DoNotOptimize(out[e].data(0));
    }
    benchmark::ClobberMemory();
  }
  state.counters["frame_pairs_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()),
                                                           benchmark::Counter::kIsRate);
  state.counters["uncovered"] = static_cast<double>(stats.uncovered_pixels);
}
BENCHMARK(BM_RenderReferenceLinearPair1080p)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace sr
