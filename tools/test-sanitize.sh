#!/usr/bin/env bash
# The whole test suite again in an address + undefined-behaviour sanitizer
# build (build-sanitize/). Run by .ci/run after tools/test.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
tools/install-deps.sh
# -O1 -g1 (line tables): what the sanitizers recommend, and half the compile
# time of -O2 -g, which CI's 30 minutes need; reports keep file:line.
cmake -S . -B build-sanitize -G Ninja -DSR_SANITIZE=ON -DSR_BUILD_BENCHMARKS=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" >/dev/null
ninja -C build-sanitize
# alloc_dealloc_mismatch=0: several test programs replace operator new with
# malloc (to count allocations) but not every overload, so ASan sees its own
# operator new paired with their free; that pairing is theirs, not a bug of
# the code under test.
# The V4L2 VM test runs in tools/test.sh only: the sanitized program under
# qemu's software CPU takes minutes that CI's 30 do not have (the V4L2 code's
# host-side tests, the conversion kernels against their reference, still
# run here).
# The display tests (display_xvfb.*, Methods/display_aspect.*) also run in
# tools/test.sh only: they are RUN_SERIAL (timing, screenshots), so here they
# would hold one core idle for about 50 s of the 30 minutes; this build does
# not even compile them, nor the VM's test_v4l2 (tests/CMakeLists.txt). So do the
# allocation-counting tests (the sanitizer owns malloc here, so they count
# less) and the solver's accuracy check (numerics, 41 s under ASan): about
# 60 s more. Left to tools/test.sh as well, for CI's margin (CI
# took 1620 s of 1800): Retargeter.SolveThreadGivesTheFramesStatsAndBitsOfOneThread,
# a determinism check (12 runs, threads 1 against 2; the short
# Retargeter.SolveThreadUnderCutsAndAResize runs the same solve-thread paths
# here); Cli.NoSteadyStateAllocationAtOneOrTwoThreads, an allocation count
# like the ones above (37 s under ASan); and two iteration-count checks of
# the solver, Solver.WarmStartNeedsAQuarterOfTheColdIterations and
# Solver.ErrorBasedStopSavesIterations (numerics, 31 s each; the other
# Solver tests run the same code here).
# LSAN_OPTIONS: tools/lsan.supp (a leak inside libx264 after an interrupted
# run); print_suppressions=0 keeps stderr to what the tests count.
# SDL_RENDER_DRIVER=software: Mesa's GL driver, which SDL loads and unloads
# with dlopen, leaks 2 x 56 bytes that LeakSanitizer can no longer name (the
# library is gone at exit); the software renderer draws the same pixels.
SDL_RENDER_DRIVER=software \
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:alloc_dealloc_mismatch=0 \
LSAN_OPTIONS=suppressions=$PWD/tools/lsan.supp:print_suppressions=0 \
UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build-sanitize --output-on-failure -j2 --timeout 900 \
    -E '^(v4l2_loopback_vm|display_xvfb\..*|Methods/display_aspect\..*|Methods/RetargeterSteadyState\..*|Solver\.NoHeapAllocationAfterOpen|Solver\.CheckModeErrorWithinTheAccuracyBoundAtTheShippedTolerance|Retargeter\.SolveThreadGivesTheFramesStatsAndBitsOfOneThread|Cli\.NoSteadyStateAllocationAtOneOrTwoThreads|Solver\.WarmStartNeedsAQuarterOfTheColdIterations|Solver\.ErrorBasedStopSavesIterations)$'
