#!/usr/bin/env bash
# The whole test suite again in an address + undefined-behaviour sanitizer
# build (build-sanitize/). Run by .ci/run after tools/test.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
tools/install-deps.sh
cmake -S . -B build-sanitize -G Ninja -DSR_SANITIZE=ON -DSR_BUILD_BENCHMARKS=OFF >/dev/null
ninja -C build-sanitize
# Leaks are checked too; libav and glibc keep a few one-time allocations for
# the process lifetime, which LeakSanitizer reports as reachable, not leaks.
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build-sanitize --output-on-failure -j2 --timeout 900
