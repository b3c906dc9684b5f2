// Renderer throughput: one stereo frame pair (two eyes) of 1920x1080 per eye
// retargeted to 1440x1080 per eye, luma and chroma, prefilter included,
// with the linear baseline mesh and with a randomly perturbed warp of the
// default 32x18 grid; the fast renderer (render_mesh, through a Renderer as
// the Retargeter holds it; AVX-512 kernels where the CPU has them), the
// same held to its AVX2 kernels, its portable path and the plain
// reference. Target (issue 5): <= 6 ms per frame pair on one core for the
// fast one. Run:
//   build-render/bin/bench_render --benchmark_repetitions=10 --benchmark_report_aggregates_only=true
// and read the _min rows (the least disturbed repetition).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <random>
#include <vector>

#include "runtime/image.h"
#include "runtime/mesh.h"
#include "runtime/methods.h"
#include "runtime/render.h"
#include "runtime/render_internal.h"

namespace sr {
namespace {

constexpr Size kSource{1920, 1080}, kTarget{1440, 1080};

struct Scene {
  Image420 eyes[2], out[2];
  WarpMesh mesh;
};

// `jitter` > 0: interior vertices of the linear mesh moved independently
// by up to +-jitter cell on each axis (a fixed seed). 0.15 ("warp"): the
// local horizontal squeeze varies between about 0.9x and 1.75x and
// source rows are sheared by up to about 0.4 px per px, rougher than a
// solved warp (which is smooth) but of its kind. 0.3 ("warp_rough"):
// squeezes up to 3.3x, folds nearly, many triangles need the scalar path;
// a stress case, not the target.
void make_scene(double jitter, Scene* s) {
  std::mt19937 rng(1);
  for (Image420& eye : s->eyes) {
    eye.allocate(kSource.width, kSource.height);
    for (int p = 0; p < Image420::kPlanes; ++p)
      for (int r = 0; r < eye.plane_height(p); ++r)
        for (int c = 0; c < eye.plane_width(p); ++c) eye.row(p, r)[c] = static_cast<uint8_t>(rng());
  }
  for (Image420& o : s->out) o.allocate(kTarget.width, kTarget.height);
  int cols, rows;
  default_grid(kSource, &cols, &rows);
  s->mesh.allocate(cols, rows);
  make_baseline_mesh(Method::kLinear, kSource, kTarget, &s->mesh);
  if (jitter > 0) {
    std::uniform_real_distribution<float> random(static_cast<float>(-jitter), static_cast<float>(jitter));
    const float cw = static_cast<float>(kTarget.width) / cols, ch = static_cast<float>(kTarget.height) / rows;
    for (int r = 1; r < rows; ++r)
      for (int c = 1; c < cols; ++c) {
        Vec2f& o = s->mesh.output[s->mesh.vertex_index(c, r)];
        o.x += random(rng) * cw;
        o.y += random(rng) * ch;
      }
  }
}

void finish(benchmark::State& state, const RenderStats& stats) {
  state.counters["frame_pairs_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()),
                                                           benchmark::Counter::kIsRate);
  state.counters["uncovered"] = static_cast<double>(stats.uncovered_pixels);
}

void BM_RenderPair1080p(benchmark::State& state, double jitter) {
  Scene s;
  make_scene(jitter, &s);
  Renderer renderers[2];
  for (Renderer& r : renderers)
    if (!r.open(kSource, kTarget).is_ok()) state.SkipWithError("open failed");
  RenderStats stats;
  for (auto _ : state) {
    for (int e = 0; e < 2; ++e) {
      (void)renderers[e].render(s.eyes[e], kSource, s.mesh, s.out[e], &stats);
      benchmark::DoNotOptimize(s.out[e].data(0));
    }
    benchmark::ClobberMemory();
  }
  finish(state, stats);
}

void BM_RenderReferencePair1080p(benchmark::State& state, double jitter) {
  Scene s;
  make_scene(jitter, &s);
  RenderStats stats;
  for (auto _ : state) {
    for (int e = 0; e < 2; ++e) {
      render_mesh_reference(s.eyes[e], kSource, s.mesh, s.out[e], &stats);
      benchmark::DoNotOptimize(s.out[e].data(0));
    }
    benchmark::ClobberMemory();
  }
  finish(state, stats);
}

// The fast renderer held to its AVX2 kernels (what a CPU without AVX-512
// runs); through the test aid, which allocates its scratch (35 KB) per call.
void BM_RenderAvx2Pair1080p(benchmark::State& state, double jitter) {
  Scene s;
  make_scene(jitter, &s);
  RenderStats stats;
  for (auto _ : state) {
    for (int e = 0; e < 2; ++e) {
      render_detail::render_mesh_kernels(s.eyes[e], kSource, s.mesh, s.out[e], &stats, render_detail::Kernels::kAvx2);
      benchmark::DoNotOptimize(s.out[e].data(0));
    }
    benchmark::ClobberMemory();
  }
  finish(state, stats);
}

void BM_RenderPortablePair1080p(benchmark::State& state, double jitter) {
  Scene s;
  make_scene(jitter, &s);
  RenderStats stats;
  for (auto _ : state) {
    for (int e = 0; e < 2; ++e) {
      render_mesh_portable(s.eyes[e], kSource, s.mesh, s.out[e], &stats);
      benchmark::DoNotOptimize(s.out[e].data(0));
    }
    benchmark::ClobberMemory();
  }
  finish(state, stats);
}


// The least disturbed repetition: on a shared machine the mean mostly
// measures the neighbours.
double min_of(const std::vector<double>& v) { return *std::min_element(v.begin(), v.end()); }

BENCHMARK_CAPTURE(BM_RenderPair1080p, linear, 0.0)->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(BM_RenderPair1080p, warp, 0.15)->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(BM_RenderPair1080p, warp_rough, 0.3)->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(BM_RenderAvx2Pair1080p, linear, 0.0)->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(BM_RenderAvx2Pair1080p, warp, 0.15)->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(BM_RenderReferencePair1080p, linear, 0.0)->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(BM_RenderReferencePair1080p, warp, 0.15)->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(BM_RenderPortablePair1080p, linear, 0.0)->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(BM_RenderPortablePair1080p, warp, 0.15)->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);

}  // namespace
}  // namespace sr
