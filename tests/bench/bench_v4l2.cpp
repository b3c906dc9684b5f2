// The V4L2 output's per-frame conversion at 1920x1080: 4:2:0 -> YUYV, the
// fast kernel and the plain reference, and 4:2:0 -> YU12 (row copies). Run:
//   build/bin/bench_v4l2 --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
// and read the _min rows.
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "io/v4l2_output.h"

namespace sr {
namespace {

constexpr int kWidth = 1920, kHeight = 1080;

Image420 random_frame() {
  Image420 img;
  img.allocate(kWidth, kHeight);
  std::mt19937 rng(11);
  for (int p = 0; p < Image420::kPlanes; ++p)
    for (int y = 0; y < img.plane_height(p); ++y)
      for (int x = 0; x < img.plane_width(p); ++x) img.row(p, y)[x] = static_cast<uint8_t>(rng());
  return img;
}

template <void (*Kernel)(const Image420&, uint8_t*, std::size_t)>
void convert(benchmark::State& state, std::size_t bytes_per_line, std::size_t bytes) {
  const Image420 img = random_frame();
  std::vector<uint8_t> out(bytes);
  for (auto _ : state) {
    Kernel(img, out.data(), bytes_per_line);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(bytes));
}

void BM_Yuyv1080pFast(benchmark::State& state) {
  convert<yuv420_to_yuyv>(state, 2 * kWidth, 2u * kWidth * kHeight);
}
void BM_Yuyv1080pReference(benchmark::State& state) {
  convert<yuv420_to_yuyv_reference>(state, 2 * kWidth, 2u * kWidth * kHeight);
}
void BM_Yu12_1080p(benchmark::State& state) {
  convert<yuv420_to_yu12>(state, kWidth, kWidth * kHeight * 3u / 2);
}
BENCHMARK(BM_Yuyv1080pFast)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Yuyv1080pReference)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Yu12_1080p)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace sr
