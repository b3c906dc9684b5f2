#!/usr/bin/env bash
# Builds the libFuzzer targets of tests/fuzz/ with clang-14 under address +
# undefined-behaviour sanitizers (build-fuzz/), replays the committed
# regressions, then fuzzes each target for FUZZ_SECONDS (default 60) from its
# seed corpus and prints one line per target. Exits non-zero on any crash,
# leak, sanitizer report, timeout or out-of-memory (docs/FUZZING.md).
#
# Needs (installs nothing; tools/install-deps.sh has them): clang-14 and
# libclang-rt-14-dev (libFuzzer and the sanitizer runtimes), llvm-14
# (llvm-symbolizer, for stack traces), plus the project's own build
# dependencies.
#
#   FUZZ_SECONDS=60 tools/fuzz.sh                # all targets
#   FUZZ_SECONDS=10 tools/fuzz.sh fuzz_options   # some targets
#   FUZZ_JOBS=2 (build parallelism), FUZZ_BUILD_DIR=build-fuzz,
#   FUZZ_PARALLEL=2 (targets fuzzed at once)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

seconds=${FUZZ_SECONDS:-60}
jobs=${FUZZ_JOBS:-2}
build=${FUZZ_BUILD_DIR:-build-fuzz}
all_targets=(fuzz_options fuzz_layout fuzz_pipeline fuzz_pipeline_allocfail)
targets=("${@:-${all_targets[@]}}")

missing=()
command -v clang-14 >/dev/null || missing+=(clang-14)
command -v clang++-14 >/dev/null || missing+=(clang-14)
if command -v clang-14 >/dev/null && [ ! -e "$(clang-14 -print-file-name=libclang_rt.fuzzer-x86_64.a)" ] &&
   [ ! -e "$(clang-14 --print-resource-dir)/lib/linux/libclang_rt.fuzzer-x86_64.a" ]; then
  missing+=(libclang-rt-14-dev)
fi
command -v llvm-symbolizer-14 >/dev/null || command -v llvm-symbolizer >/dev/null || missing+=(llvm-14)
command -v cmake >/dev/null || missing+=(cmake)
command -v ninja >/dev/null || missing+=(ninja-build)
if [ ${#missing[@]} -gt 0 ]; then
  echo "fuzz: missing Debian packages: ${missing[*]} (apt-get install ${missing[*]}, or tools/install-deps.sh)" >&2
  exit 1
fi
symbolizer=$(command -v llvm-symbolizer-14 || command -v llvm-symbolizer)
[ -x /usr/lib/llvm-14/bin/llvm-symbolizer ] && symbolizer=/usr/lib/llvm-14/bin/llvm-symbolizer

# Per target: -timeout= (seconds for one input), -max_len= (bytes) and the
# seed corpus directory (the allocation-failure target shares the
# pipeline's clips).
declare -A timeout_s=([fuzz_options]=5 [fuzz_layout]=5 [fuzz_pipeline]=30 [fuzz_pipeline_allocfail]=30)
declare -A max_len=([fuzz_options]=1024 [fuzz_layout]=512 [fuzz_pipeline]=40000 [fuzz_pipeline_allocfail]=40000)
declare -A corpus=([fuzz_options]=fuzz_options [fuzz_layout]=fuzz_layout [fuzz_pipeline]=fuzz_pipeline
                   [fuzz_pipeline_allocfail]=fuzz_pipeline)
for t in "${targets[@]}"; do
  [ -n "${corpus[$t]:-}" ] || { echo "fuzz: unknown target '$t' (${all_targets[*]})" >&2; exit 1; }
done

# --- build: only the libraries the targets link, in their own build dir.
# -O2 -g without NDEBUG: asserts stay on, stacks stay readable, and the
# warp (Eigen) is not ten times slower than it need be.
build_start=$(date +%s)
CC=clang-14 CXX=clang++-14 cmake -S . -B "$build" -G Ninja \
  -DCMAKE_BUILD_TYPE=Fuzz -DCMAKE_C_FLAGS_FUZZ="-O1 -g1" -DCMAKE_CXX_FLAGS_FUZZ="-O1 -g1" \
  -DCMAKE_C_FLAGS="-fsanitize=fuzzer-no-link" -DCMAKE_CXX_FLAGS="-fsanitize=fuzzer-no-link" \
  -DSR_SANITIZE=ON -DSR_BUILD_FUZZERS=ON -DSR_BUILD_TESTS=OFF -DSR_BUILD_BENCHMARKS=OFF >/dev/null
ninja -C "$build" -j"$jobs" "${targets[@]}"
echo "fuzz: build took $(( $(date +%s) - build_start )) s"

# Crashes abort with a report; leaks are reported at the end of a run; the
# symbolizer turns addresses into file:line.
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:symbolize=1:external_symbolizer_path=$symbolizer"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1:external_symbolizer_path=$symbolizer"

scratch=$(mktemp -d /tmp/sr-fuzz.XXXXXX)
# The pipeline targets write their output clips here (memory, not disk).
shm=$(mktemp -d /dev/shm/sr-fuzz.XXXXXX)
export SR_FUZZ_SCRATCH="$shm"
trap 'rm -rf "$scratch" "$shm"' EXIT
# One target: its regressions, then the fuzzing run. Writes its summary line
# to $scratch/$t.summary and $scratch/$t.failed on a failure.
run_target() {
  local t=$1 bin dir regressions rc execs rate last cov ft verdict keep
  bin="$build/bin/$t"
  dir="$scratch/$t"
  mkdir -p "$dir/corpus" "$dir/artifacts"
  # The runs write new inputs into the corpus: a copy, never the source tree.
  cp -r "tests/fuzz/corpus/${corpus[$t]}/." "$dir/corpus/"
  common=(-timeout="${timeout_s[$t]}" -rss_limit_mb=2048 -max_len="${max_len[$t]}" -artifact_prefix="$dir/artifacts/")
  # The pipeline warns on standard error for every input; keep the log
  # readable (libFuzzer's own lines and sanitizer reports still print).
  case $t in fuzz_pipeline*) common+=(-close_fd_mask=3) ;; esac

  # 1. The committed regressions, each replayed once.
  regressions=()
  if [ -d "tests/fuzz/regressions/$t" ]; then
    while IFS= read -r -d '' f; do regressions+=("$f"); done \
      < <(find "tests/fuzz/regressions/$t" -type f ! -name '*.md' -print0 | sort -z)
  fi
  if [ ${#regressions[@]} -gt 0 ]; then
    if ! timeout $(( ${#regressions[@]} * ${timeout_s[$t]} + 60 )) "$bin" "${common[@]}" -runs=1 "${regressions[@]}" \
         >"$dir/regressions.log" 2>&1; then
      echo "fuzz: $t: a regression input fails again:" >&2
      tail -n 40 "$dir/regressions.log" >&2
      printf '%-26s regressions (%d) FAIL\n' "$t" ${#regressions[@]} > "$scratch/$t.summary"
      touch "$scratch/$t.failed"
      return
    fi
  fi

  # 2. Fuzz for the time budget. timeout(1) is the backstop should libFuzzer
  # itself hang (it would be a FAIL).
  rc=0
  timeout $(( seconds + ${timeout_s[$t]} + 120 )) "$bin" "${common[@]}" -seed=1 -max_total_time="$seconds" \
    -print_final_stats=1 "$dir/corpus" >"$dir/fuzz.log" 2>&1 || rc=$?
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$dir/fuzz.log" | tail -n 1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$dir/fuzz.log" | tail -n 1)
  last=$(grep -E '^#[0-9]+' "$dir/fuzz.log" | tail -n 1 || true)
  cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
  ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
  mkdir -p "$root/$build/fuzz-logs"
  cp "$dir/fuzz.log" "$root/$build/fuzz-logs/$t.log"
  verdict=PASS
  if [ "$rc" -ne 0 ] || [ -n "$(ls -A "$dir/artifacts")" ]; then
    verdict=FAIL
    touch "$scratch/$t.failed"
    keep="$root/$build/fuzz-artifacts/$t"
    mkdir -p "$keep"
    cp -r "$dir/artifacts/." "$keep/" 2>/dev/null || true
    cp "$dir/fuzz.log" "$keep/fuzz.log"
    echo "fuzz: $t failed (exit $rc); log and crashing inputs in $keep:" >&2
    grep -E 'ERROR|SUMMARY|runtime error|Test unit written|deadly signal|timeout' "$dir/fuzz.log" | head -n 20 >&2 || true
  fi
  printf '%-26s %4s s  %9s execs  %7s exec/s  cov %6s  ft %6s  %s\n' "$t" "$seconds" "${execs:-?}" \
    "${rate:-?}" "${cov:-?}" "${ft:-?}" "$verdict" > "$scratch/$t.summary"
}

# libFuzzer runs one process on one core: two targets at a time use both
# cores (each still gets its full time budget). FUZZ_PARALLEL=4 runs all four
# at once, each for its full wall time on half a core (CI: it saves a minute
# of the 30).
parallel=${FUZZ_PARALLEL:-2}
pids=()
for t in "${targets[@]}"; do
  run_target "$t" &
  pids+=($!)
  if [ ${#pids[@]} -ge "$parallel" ]; then
    wait "${pids[@]}" || true
    pids=()
  fi
done
[ ${#pids[@]} -eq 0 ] || wait "${pids[@]}" || true
failed=0
for t in "${targets[@]}"; do [ ! -e "$scratch/$t.failed" ] || failed=1; done

echo "fuzz: $seconds s per target, -seed=1 (logs: $build/fuzz-logs/)"
for t in "${targets[@]}"; do cat "$scratch/$t.summary" 2>/dev/null || echo "$t: no result FAIL"; done
exit $failed
