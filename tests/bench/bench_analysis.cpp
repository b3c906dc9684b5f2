// Significance stage throughput: analysis of one stereo frame pair of
// 1920x1080 per eye (sbs, full-width eyes), from stored pixels to both
// GridSignificance records. Target: <= 8 ms per pair on one core.
#include <benchmark/benchmark.h>

#include <vector>

#include "runtime/analysis/kernels.h"
#include "runtime/analysis/segmentation.h"
#include "runtime/analysis/segmentation_ref.h"
#include "runtime/analysis/significance.h"
#include "platform/mesh.h"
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

// The segmenter alone, fast and plain (segmentation_ref.cpp), on the
// analysis-size planes (320x180 per eye) of the same 1080p clip: blurred
// Y, U, V, saliency 0, disparity 0, no camera motion.
template <typename Segmenter>
void BM_Segmenter(benchmark::State& state) {
  constexpr int kFrames = 8, W = 320, H = 180;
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
  analysis::BoxDownscaler dy, dc;
  dy.open(1920, 1080, W, H), dc.open(960, 540, W, H);
  std::vector<analysis::Plane8> planes(static_cast<std::size_t>(kFrames) * 2 * analysis::kFeatures);
  analysis::Plane8 raw, tmp;
  raw.allocate(W, H), tmp.allocate(W, H);
  for (int t = 0; t < kFrames; ++t) {
    (void)gen.render(t);
    for (int e = 0; e < 2; ++e)
      for (int p = 0; p < analysis::kFeatures; ++p) {
        analysis::Plane8& out = planes[(t * 2 + e) * analysis::kFeatures + p];
        out.allocate(W, H);
        if (p == 3) continue;
        const Image420& img = gen.stored_eye(e);
        (p == 0 ? dy : dc).run(img.data(p), img.stride(p), &raw);
        analysis::blur121(raw, &tmp, &out);
      }
  }
  analysis::PlaneF disp;
  disp.allocate(W, H);
  analysis::SegmenterSettings st;
  st.width = W, st.height = H;
  Segmenter seg;
  seg.open(st);
  int64_t frame = 0;
  for (auto _ : state) {
    const int t = static_cast<int>(frame % kFrames);
    const analysis::Plane8* f[2][analysis::kFeatures];
    for (int e = 0; e < 2; ++e)
      for (int p = 0; p < analysis::kFeatures; ++p) f[e][p] = &planes[(t * 2 + e) * analysis::kFeatures + p];
    seg.run(f[0], f[1], &disp, 0.0f, 0.0f);
    benchmark::DoNotOptimize(seg.labels(0));
    ++frame;
  }
  state.counters["regions"] = seg.count();
}
BENCHMARK_TEMPLATE(BM_Segmenter, analysis::VolumeSegmenter)->Unit(benchmark::kMillisecond)->MinTime(1.0);
BENCHMARK_TEMPLATE(BM_Segmenter, analysis::ReferenceVolumeSegmenter)->Unit(benchmark::kMillisecond)->MinTime(1.0);

}  // namespace
}  // namespace sr
