// Significance stage throughput: analysis of one stereo frame pair of
// 1920x1080 per eye (sbs, full-width eyes), from stored pixels to both
// GridSignificance records. Target: <= 8 ms per pair on one core.
#include <benchmark/benchmark.h>

#include <vector>

#include "runtime/analysis/significance.h"
#include "runtime/mesh.h"
#include "tools/sample/sample_generator.h"

namespace sr {
namespace {

void BM_AnalysisPair1080p(benchmark::State& state) {
  constexpr int kFrames = 8;
  sample::SampleSettings ss;
  ss.eye_size = Size{1920, 1080};
  ss.frames = kFrames;
  ss.objects = 4;
  ss.pan_px_per_frame = 4;
  sample::SampleGenerator gen;
  if (!gen.open(ss).is_ok()) {
    state.SkipWithError("sample generator");
    return;
  }
  // Frames rendered up front, so only the analysis is timed.
  std::vector<Image420> eyes(2 * kFrames);
  for (int t = 0; t < kFrames; ++t) {
    (void)gen.render(t);
    for (int e = 0; e < 2; ++e) {
      const Image420& src = gen.stored_eye(e);
      eyes[2 * t + e].allocate(src.width(), src.height());
      copy_rect(src, ImageRect{0, 0, src.width(), src.height()}, eyes[2 * t + e]);
    }
  }
  AnalysisSettings as;
  int cols, rows;
  default_grid(ss.eye_size, &cols, &rows);
  as.grid = GridSpec{cols, rows, 1920, 1080};
  as.stored_width = 1920, as.stored_height = 1080;
  as.target_width = 1440, as.target_height = 1080;
  SignificanceAnalyzer an;
  if (!an.open(as).is_ok()) {
    state.SkipWithError("analyzer open");
    return;
  }
  GridSignificance g[2];
  g[0].allocate(as.grid), g[1].allocate(as.grid);
  AnalysisFrameStats stats;
  int64_t frame = 0;
  for (auto _ : state) {
    const int t = static_cast<int>(frame % kFrames);
    (void)an.analyze(eyes[2 * t], &eyes[2 * t + 1], frame, &g[0], &g[1], &stats);
    benchmark::DoNotOptimize(g[0].left.data());
    ++frame;
  }
  state.counters["regions"] = stats.regions;
  state.counters["frame_pairs_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_AnalysisPair1080p)->Unit(benchmark::kMillisecond)->MinTime(2.0);

}  // namespace
}  // namespace sr
