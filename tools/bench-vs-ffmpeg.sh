#!/usr/bin/env bash
# End-to-end throughput of stereoretarget against plain ffmpeg scaling, on the
# same 1920x1080-per-eye side-by-side sample, both writing raw video into a
# null sink. Runs the two alternately REPEAT times (rounds) and prints the
# median of each, their ratio, and the median of the rounds' own ratios
# (timings on a shared machine are noisy: compare within one run).
#   tools/bench-vs-ffmpeg.sh [--method M] [--frames N] [--repeat R] [--threads T] [--steady N2]
# It also times both on an N2-frame clip (N2 > N; by default 5 N, --steady 0
# skips it) of the same content, and splits each tool's time into startup
# and steady state: the steady rate is (N2 - N) / (t2 - t), the startup
# t - N / rate. The steady rate is a player's: a film plays for an hour, and
# a short clip weighs the start-up (process, libav, the frame pools) heavily.
# After each figure a "targets:" line says whether the runtime's targets (60
# fps, half of ffmpeg's throughput) are met. By default both run as the
# targets are set: --method floating, and each
# program's own thread count (stereoretarget and ffmpeg both use every CPU
# they may run on); --threads T passes T to both.
set -euo pipefail
cd "$(dirname "$0")/.."
method=floating frames=120 repeat=3 threads=default steady=auto
while [ $# -gt 0 ]; do
  case "$1" in
    --method) method=$2; shift 2 ;;
    --frames) frames=$2; shift 2 ;;
    --repeat) repeat=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --steady) steady=$2; shift 2 ;;
    *) echo "bench-vs-ffmpeg: unknown option $1" >&2; exit 2 ;;
  esac
done
bin=build/bin
[ -x $bin/stereoretarget ] || tools/build.sh >/dev/null
work=build/bench-vs-ffmpeg
mkdir -p $work
clip_of() {  # the N-frame sample, made once
  local c=$work/sample_1080p_sbs_$1.mkv
  [ -f "$c" ] || $bin/stereoretarget-sample -o "$c" --truth $work/truth_$1.json --size 1920x1080 \
    --frames "$1" --layout sbs --objects 4 --pan 2 --seed 7 2>/dev/null
  echo "$c"
}

time_of() {  # prints wall seconds of the command; a failed command fails the benchmark
  local t0 t1
  t0=$(date +%s.%N)
  if ! "$@" >/dev/null 2>&1; then echo "bench-vs-ffmpeg: failed: $*" >&2; return 1; fi
  t1=$(date +%s.%N)
  awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.4f\n", b - a}'
}
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }

ours_threads=() theirs_threads=()
if [ "$threads" != default ]; then ours_threads=(--threads "$threads") theirs_threads=(-threads "$threads"); fi
ours() { time_of $bin/stereoretarget -i "$1" --aspect 4:3 --method "$method" "${ours_threads[@]}" -o - --quiet; }
theirs() { time_of ffmpeg -v error "${theirs_threads[@]}" -i "$1" -vf scale=2880:1080 -f rawvideo -; }
# The runtime's targets on this 2-core machine: >= 60 fps end to end and at
# least half of the ffmpeg pipeline's throughput.
verdict() {  # LABEL FPS RATIO
  awk -v l="$1" -v f="$2" -v r="$3" 'BEGIN {
    printf "%s: 60 fps %s (%.1f), half of ffmpeg %s (%.2f)\n", l, (f >= 60 ? "met" : "MISSED"), f, (r >= 0.5 ? "met" : "MISSED"), r
  }'
}
report() {  # CLIP FRAMES OURS_MEDIAN FFMPEG_MEDIAN PAIRED_RATIO_MEDIAN
  local ours_fps theirs_fps ratio
  ours_fps=$(awk -v n="$2" -v t="$3" 'BEGIN {print n / t}')
  theirs_fps=$(awk -v n="$2" -v t="$4" 'BEGIN {print n / t}')
  ratio=$(awk -v a="$4" -v b="$3" 'BEGIN {print a / b}')
  printf 'clip: %s (%d frames, 1920x1080 per eye, sbs), threads %s, median of %d runs\n' "$1" "$2" "$threads" "$repeat"
  printf 'stereoretarget --method %-9s %7.1f fps  (%.2f s)\n' "$method" "$ours_fps" "$3"
  printf 'ffmpeg -vf scale=2880:1080     %7.1f fps  (%.2f s)\n' "$theirs_fps" "$4"
  printf 'ratio (ours / ffmpeg)          %7.2f  (median of the rounds'"'"' own ratios: %.2f)\n' "$ratio" "$5"
  verdict targets "$ours_fps" "$ratio"
}

[ "$steady" = auto ] && steady=$((5 * frames))
if [ "$steady" -gt 0 ] && [ "$steady" -le "$frames" ]; then
  echo "bench-vs-ffmpeg: --steady must exceed --frames" >&2; exit 2
fi
clip=$(clip_of "$frames")
[ "$steady" -gt 0 ] && clip2=$(clip_of "$steady")
# Each round runs ours and ffmpeg on the short clip, then on the long one,
# back to back, so the ratios of one round share the machine's speed of
# those seconds (it drifts by 20-40% over minutes here); the medians of the
# rounds' own ratios are the figures that drift least.
o1=() f1=() o2=() f2=() r1=() r2=() rs=()
for _ in $(seq "$repeat"); do
  a=$(ours "$clip") || exit 1
  b=$(theirs "$clip") || exit 1
  o1+=("$a") f1+=("$b") r1+=("$(awk -v a="$a" -v b="$b" 'BEGIN {print b / a}')")
  [ "$steady" -gt 0 ] || continue
  c=$(ours "$clip2") || exit 1
  d=$(theirs "$clip2") || exit 1
  o2+=("$c") f2+=("$d") r2+=("$(awk -v a="$c" -v b="$d" 'BEGIN {print b / a}')")
  rs+=("$(awk -v a="$a" -v b="$b" -v c="$c" -v d="$d" 'BEGIN {print (d - b) / (c - a)}')")
done
med() { printf '%s\n' "$@" | median; }
report "$clip" "$frames" "$(med "${o1[@]}")" "$(med "${f1[@]}")" "$(med "${r1[@]}")"
[ "$steady" -gt 0 ] || exit 0
report "$clip2" "$steady" "$(med "${o2[@]}")" "$(med "${f2[@]}")" "$(med "${r2[@]}")"
# Steady rates (ours, ffmpeg's), their ratio, and each tool's startup.
read -r ro rf steady_ratio start_ours start_theirs < <(awk -v n1="$frames" -v n2="$steady" \
    -v o1="$(med "${o1[@]}")" -v o2="$(med "${o2[@]}")" -v f1="$(med "${f1[@]}")" -v f2="$(med "${f2[@]}")" 'BEGIN {
  ro = (n2 - n1) / (o2 - o1); rf = (n2 - n1) / (f2 - f1)
  print ro, rf, ro / rf, o1 - n1 / ro, f1 - n1 / rf
}')
printf 'steady state (frames %d..%d): stereoretarget %.1f fps, ffmpeg %.1f fps, ratio %.2f (median of the rounds'"'"' own: %.2f)\n' \
  "$frames" "$steady" "$ro" "$rf" "$steady_ratio" "$(med "${rs[@]}")"
printf 'startup: stereoretarget %.2f s, ffmpeg %.2f s\n' "$start_ours" "$start_theirs"
verdict "steady state targets" "$ro" "$steady_ratio"
