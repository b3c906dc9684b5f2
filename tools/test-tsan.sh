#!/usr/bin/env bash
# The tests that run threads, in a thread-sanitizer build (build-tsan/): the
# decode stage against its consumer, the whole pipeline with --threads 2
# (replay and signals), the renderers on two threads, the retargeter with its
# render, analysis and solve threads (CApi.FloatingWith..., CApi.BorrowedFrames... (the
# lent input), Retargeter.RenderAhead...,
# Retargeter.SolveThreadUnderCutsAndAResize). (The display
# tests are left out: SDL's and X11's own threads are not instrumented.) Run by .ci/run.
# Of the signal tests, the floating method's SIGINT case is left to the
# other suites: SIGINT and SIGTERM share one handler (platform/stop_signal.cpp),
# and each floating case takes about 115 s under TSan (CI's margin).
set -euo pipefail
cd "$(dirname "$0")/.."
tools/install-deps.sh
# -O1 -g1: as tools/test-sanitize.sh (half the compile time of -O2 -g).
cmake -S . -B build-tsan -G Ninja -DSR_TSAN=ON -DSR_BUILD_BENCHMARKS=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" >/dev/null
ninja -C build-tsan stereoretarget stereoretarget-sample test_decode_stage test_replay test_faults test_render_fast test_c_api test_retargeter
# halt_on_error: a race fails the test that found it.
TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 suppressions=$PWD/tools/tsan.supp" \
  ctest --test-dir build-tsan --output-on-failure -j2 --timeout 900 \
  -R '^(DecodeStage\.|Replay\.|Faults/SignalAtFrame\.LeavesAValidFileOfWhatWasWritten/(linear_sigint|linear_sigterm|floating_sigterm)|Renderer\.SameBitsOnAnyThread|CApi\.FloatingWithWindowSettings.*|CApi\.BorrowedFrames.*|Retargeter\.RenderAhead.*|Retargeter\.SolveThreadUnderCutsAndAResize)'
