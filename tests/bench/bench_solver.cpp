// The warp solver per window: cold against warm, per preconditioner, at the
// default 32x18 grid (640x360 and 1920x1080 per eye: cells scale, the grid
// does not), W = 30, S = 8, both eyes, the shipped tolerance, one thread.
// Counters: iterations per window, ms per window, ms per frame amortised
// (= window ms / stride; wall time: under load read the CPU column, one
// benchmark iteration being one window); BM_SolveWindowCheck: error_px_max.
//
//   ninja -C build-solver bench_solver && build-solver/bin/bench_solver
#include <benchmark/benchmark.h>

#include <algorithm>
#include <vector>

#include "solver/synthetic_significance.h"
#include "solver/warp_solver.h"

namespace sr {
namespace {

struct Fixture {
  std::vector<GridSignificance> sig;
  std::vector<const GridSignificance*> ptr;
};

Fixture make_fixture(const GridSpec& grid, int frames) {
  Fixture fx;
  const SyntheticScene scene = random_synthetic_scene(grid, 7, 5);
  fx.sig.resize(static_cast<std::size_t>(frames) * 2);
  for (int f = 0; f < frames; ++f)
    for (int e = 0; e < 2; ++e) make_synthetic_significance(scene, f, e, &fx.sig[f * 2 + e]);
  for (const GridSignificance& g : fx.sig) fx.ptr.push_back(&g);
  return fx;
}

// Arguments: source height (360 or 1080), cold (0/1), preconditioner.
void BM_SolveWindow(benchmark::State& state) {
  const int h = static_cast<int>(state.range(0)), w = h * 16 / 9;
  const bool cold = state.range(1) != 0;
  WarpSolverSettings s;
  s.grid = GridSpec{32, 18, w, h};
  s.target_width = h * 4 / 3;
  s.target_height = h;
  s.cold_start = cold;
  s.preconditioner = static_cast<WarpSolverSettings::Preconditioner>(state.range(2));
  const int frames = 30 + 8 * 12;
  static Fixture fx360 = make_fixture(GridSpec{32, 18, 640, 360}, frames);
  static Fixture fx1080 = make_fixture(GridSpec{32, 18, 1920, 1080}, frames);
  const Fixture& fx = h == 360 ? fx360 : fx1080;
  WarpSolver solver;
  if (!solver.open(s).is_ok()) {
    state.SkipWithError("open failed");
    return;
  }
  solver.begin_scene();
  // Steady state: the first window of the scene is always cold; skip it.
  WindowReport rep;
  solver.solve(fx.ptr.data(), 30, &rep, 8);
  solver.advance(8);
  int start = 8;
  double iterations = 0, ms = 0;
  long windows = 0;
  for (auto _ : state) {
    if (start + 30 > frames) {
      state.PauseTiming();
      solver.begin_scene();
      solver.solve(fx.ptr.data(), 30, &rep, 8);
      solver.advance(8);
      start = 8;
      state.ResumeTiming();
    }
    solver.solve(fx.ptr.data() + static_cast<std::size_t>(start) * 2, 30, &rep, 8);
    solver.advance(8);
    start += 8;
    iterations += rep.iterations;
    ms += rep.solve_ms;
    ++windows;
  }
  state.counters["iterations"] = iterations / std::max<long>(1, windows);
  state.counters["ms_window"] = ms / std::max<long>(1, windows);
  state.counters["ms_frame"] = ms / std::max<long>(1, windows) / 8;
}
BENCHMARK(BM_SolveWindow)
    ->ArgNames({"h", "cold", "pre"})
    ->ArgsProduct({{360, 1080}, {0, 1}, {0, 1, 2}})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(10);

// The accuracy bound at the shipped tolerance on the same windows
// (error_px_max <= 0.05 px): --solver-check's 1e-10 re-solve of every window,
// so the time here is not the solver's. Counters: error_px_max over the
// windows, and the iterations of the shipped solve for comparison.
void BM_SolveWindowCheck(benchmark::State& state) {
  const int h = static_cast<int>(state.range(0)), w = h * 16 / 9;
  WarpSolverSettings s;
  s.grid = GridSpec{32, 18, w, h};
  s.target_width = h * 4 / 3;
  s.target_height = h;
  s.cold_start = state.range(1) != 0;
  s.check = true;
  const int frames = 30 + 8 * 12;
  static Fixture fx360 = make_fixture(GridSpec{32, 18, 640, 360}, frames);
  static Fixture fx1080 = make_fixture(GridSpec{32, 18, 1920, 1080}, frames);
  const Fixture& fx = h == 360 ? fx360 : fx1080;
  WarpSolver solver;
  if (!solver.open(s).is_ok()) {
    state.SkipWithError("open failed");
    return;
  }
  double err = 0, iterations = 0;
  long windows = 0, fallbacks = 0;
  for (auto _ : state) {
    solver.begin_scene();
    for (int start = 0; start + 30 <= frames; start += 8) {
      WindowReport rep;
      solver.solve(fx.ptr.data() + static_cast<std::size_t>(start) * 2, 30, &rep, 8);
      solver.advance(8);
      err = std::max(err, rep.error_px);
      iterations += rep.iterations;
      fallbacks += rep.fallback ? 1 : 0;
      ++windows;
    }
  }
  state.counters["error_px_max"] = err;
  state.counters["iterations"] = iterations / std::max<long>(1, windows);
  state.counters["fallbacks"] = static_cast<double>(fallbacks);
}
BENCHMARK(BM_SolveWindowCheck)
    ->ArgNames({"h", "cold"})
    ->ArgsProduct({{360, 1080}, {0, 1}})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

// Kernel throughput: the matrix-free operator against the assembled
// reference (Eigen sparse product), one window of both eyes.
void BM_Operator(benchmark::State& state) {
  const bool reference = state.range(0) != 0;
  WarpSolverSettings s;
  s.grid = GridSpec{32, 18, 640, 360};
  s.target_width = 480;
  s.target_height = 360;
  static Fixture fx = make_fixture(s.grid, 30);
  WarpSolver solver;
  solver.open(s);
  WindowReport rep;
  solver.solve(fx.ptr.data(), 30, &rep, 8);
  const int n = solver.vector_length();
  std::vector<double> u(solver.solution(), solver.solution() + n), out(n);
  Eigen::SparseMatrix<double> a;
  Eigen::VectorXd b, x = Eigen::Map<Eigen::VectorXd>(u.data(), n), y(n);
  double c0;
  if (reference) solver.build_reference(&a, &b, &c0);
  for (auto _ : state) {
    if (reference) {
      y.noalias() = a * x;
      benchmark::DoNotOptimize(y.data());
    } else {
      solver.apply_operator(u.data(), out.data());
      benchmark::DoNotOptimize(out.data());
    }
  }
  state.counters["nnz"] = reference ? static_cast<double>(a.nonZeros()) : 0;
}
BENCHMARK(BM_Operator)->ArgNames({"reference"})->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace sr
