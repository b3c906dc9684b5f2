#!/usr/bin/env bash
# End-to-end throughput of stereoretarget against plain ffmpeg scaling, on the
# same 1920x1080-per-eye side-by-side sample, both writing raw video into a
# null sink. Runs the two alternately REPEAT times and prints the median of
# each, and their ratio (timings on a shared machine are noisy: compare
# within one run).
#   tools/bench-vs-ffmpeg.sh [--method M] [--frames N] [--repeat R] [--threads T]
set -euo pipefail
cd "$(dirname "$0")/.."
method=linear frames=120 repeat=3 threads=1
while [ $# -gt 0 ]; do
  case "$1" in
    --method) method=$2; shift 2 ;;
    --frames) frames=$2; shift 2 ;;
    --repeat) repeat=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    *) echo "bench-vs-ffmpeg: unknown option $1" >&2; exit 2 ;;
  esac
done
bin=build/bin
[ -x $bin/stereoretarget ] || tools/build.sh >/dev/null
work=build/bench-vs-ffmpeg
mkdir -p $work
clip=$work/sample_1080p_sbs_$frames.mkv
[ -f "$clip" ] || $bin/stereoretarget-sample -o "$clip" --truth $work/truth.json --size 1920x1080 \
  --frames "$frames" --layout sbs --objects 4 --pan 2 --seed 7 2>/dev/null

time_of() {  # prints wall seconds of the command
  local t0 t1
  t0=$(date +%s.%N); "$@" >/dev/null 2>&1; t1=$(date +%s.%N)
  awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.4f\n", b - a}'
}
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }

ours=() theirs=()
for _ in $(seq "$repeat"); do
  ours+=("$(time_of $bin/stereoretarget -i "$clip" --aspect 4:3 --method "$method" --threads "$threads" -o - --quiet)")
  theirs+=("$(time_of ffmpeg -v error -threads "$threads" -i "$clip" -vf scale=2880:1080 -f rawvideo -)")
done
o=$(printf '%s\n' "${ours[@]}" | median)
f=$(printf '%s\n' "${theirs[@]}" | median)
printf 'clip: %s (%d frames, 1920x1080 per eye, sbs), threads %d, median of %d runs\n' "$clip" "$frames" "$threads" "$repeat"
printf 'stereoretarget --method %-9s %7.1f fps  (%.2f s)\n' "$method" "$(awk -v n="$frames" -v t="$o" 'BEGIN {print n / t}')" "$o"
printf 'ffmpeg -vf scale=2880:1080     %7.1f fps  (%.2f s)\n' "$(awk -v n="$frames" -v t="$f" 'BEGIN {print n / t}')" "$f"
printf 'ratio (ours / ffmpeg)          %7.2f\n' "$(awk -v a="$f" -v b="$o" 'BEGIN {print a / b}')"
