#!/bin/sh
# Regenerates docs/RESULTS.md: every method on a synthetic suite (with ground
# truth) and on the real clips of ../shared/data/stereo/ (when present), for
# 16:9 -> 4:3 and one vertical case (16:9 -> 21:9), averaged per method.
#   tools/eval/run-suite.sh [--sheets] [BUILD_DIR]      (default: build)
# SR_SUITE_DIR (default BUILD_DIR/eval-suite) is where it works,
# SR_SUITE_RESULTS (default docs/RESULTS.md) what it writes.
# Clips are kept small (640x360, 60 frames; real videos cut to 60 frames and
# scaled to 640 px wide) so the whole suite takes minutes. The object figures
# come from boxes: the sample's own (--boxes) for the synthetic clips,
# tools/eval/objects/<name>.json for a real clip when that file exists.
# --sheets also writes the contact sheets (docs/EVAL.md) to
# $WORK/sheets/<case>/; they need every method's video, which costs time, and
# they hold frames of footage that is not ours, so they are never committed.
set -eu
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
SHEETS=0
if [ "${1:-}" = --sheets ]; then
  SHEETS=1
  shift
fi
BUILD=${1:-$ROOT/build}
case $BUILD in /*) ;; *) BUILD=$ROOT/$BUILD ;; esac
BIN=$BUILD/bin
DATA=$ROOT/../shared/data/stereo
WORK=${SR_SUITE_DIR:-$BUILD/eval-suite}
METHODS=${SR_SUITE_METHODS:-floating,fixed,linear,crop,letterbox,nonlinear,widezoom}
rm -rf "$WORK"
mkdir -p "$WORK/clips" "$WORK/results"

for p in stereoretarget stereoretarget-sample stereoretarget-eval; do
  [ -x "$BIN/$p" ] || { echo "run-suite: $BIN/$p is missing (build it first)" >&2; exit 1; }
done

# name: sample options (motions, depths, pans, cuts)
SYNTH="
static3:--objects 3 --seed 1
pan2:--objects 3 --pan 2 --seed 2
pan-fast:--objects 2 --pan 5 --seed 3
cuts2:--objects 3 --cuts 2 --seed 4
crowd6:--objects 6 --seed 5
edge-pan-cut:--objects 4 --pan 3 --cuts 1 --seed 6
single:--objects 1 --pan 1 --seed 7
"
echo "$SYNTH" | while IFS=: read -r name opts; do
  [ -n "$name" ] || continue
  # shellcheck disable=SC2086
  "$BIN/stereoretarget-sample" -o "$WORK/clips/$name.y4m" --size 640x360 --frames 60 $opts \
    --truth "$WORK/clips/$name.json" --boxes "$WORK/clips/$name.boxes.json" 2>/dev/null
done

# Real clips: the videos cut to 60 frames and scaled to 640 px per eye (an
# ffmpeg-free path: stereoretarget itself does the scaling with --size and
# the linear method, which is then the "source" of the evaluation).
real_video() {  # name file layout [file_right]
  name=$1 file=$2 layout=$3 right=${4:-}
  [ -f "$DATA/$file" ] || return 0
  if [ -n "$right" ]; then
    [ -f "$DATA/$right" ] || return 0
    set -- -i "$DATA/$file" -i "$DATA/$right"
  else
    set -- -i "$DATA/$file" --in-layout "$layout"
  fi
  echo "$name" >> "$WORK/real.list"
  printf '%s\n' "$@" > "$WORK/clips/$name.args"
}
: > "$WORK/real.list"
real_video sav048_corridor sav048_corridor_scooter_L.mp4 separate sav048_corridor_scooter_R.mp4
real_video euroc_micro euroc_micro_rect_sbs_full.mp4 sbs
real_video bida_office bida_demo_office_tab_full.mp4 tab
for pair in "middlebury2006_aloe middlebury2006_aloe_L.jpg middlebury2006_aloe_R.jpg" \
            "middlebury2003_cones middlebury2003_cones_im2.png middlebury2003_cones_im6.png" \
            "middlebury2006_cloth3 middlebury2006_cloth3_view1.png middlebury2006_cloth3_view5.png" \
            "middlebury2006_wood2 middlebury2006_wood2_view1.png middlebury2006_wood2_view5.png" \
            "foundationstereo_desk foundationstereo_desk_left.png foundationstereo_desk_right.png" \
            "sid_campus sid_campus_ccw_clear_day_002_left.png sid_campus_ccw_clear_day_002_right.png" \
            "sid_city_rain sid_city_rain_day_013_left.png sid_city_rain_day_013_right.png"; do
  set -- $pair
  real_video "$1" "$2" separate "$3"
done

# Shrinks a real video to 640 px per eye (stereoretarget --method linear,
# lossless sbs y4m) and keeps its first 60 frames (y4m frames have a fixed
# size: "FRAME\n" + W*H*3/2 bytes after the header line).
prepare_real() {  # name -> prints the eval input options
  name=$1
  args=$(tr '\n' ' ' < "$WORK/clips/$name.args")
  case $name in
    euroc_micro) size=640x408 ;;   # 752x480 per eye
    *) size=640x360 ;;             # 1280x720 per eye
  esac
  case $args in
    *.mp4*)
      # shellcheck disable=SC2086
      "$BIN/stereoretarget" $args --size "$size" --method linear --out-layout sbs -o "$WORK/clips/$name.full.y4m" \
        --quiet 2>>"$WORK/eval.log"
      w=${size%x*} h=${size#*x}
      header=$(head -n 1 "$WORK/clips/$name.full.y4m" | wc -c)
      head -c $((header + 60 * (6 + 2 * w * h * 3 / 2))) "$WORK/clips/$name.full.y4m" > "$WORK/clips/$name.y4m"
      rm -f "$WORK/clips/$name.full.y4m"
      echo "-i $WORK/clips/$name.y4m --in-layout sbs" ;;
    *) echo "$args" ;;
  esac
}

run_case() {  # label aspect
  label=$1 aspect=$2
  mkdir -p "$WORK/results/$label"
  if [ "$SHEETS" = 1 ]; then
    sheets="--sheets $WORK/sheets/$label"
  else
    sheets=
  fi
  echo "$SYNTH" | while IFS=: read -r name opts; do
    [ -n "$name" ] || continue
    # shellcheck disable=SC2086
    "$BIN/stereoretarget-eval" -i "$WORK/clips/$name.y4m" --in-layout sbs --truth "$WORK/clips/$name.json" \
      --objects "$WORK/clips/$name.boxes.json" --aspect "$aspect" --methods "$METHODS" --name "$name" \
      --json "$WORK/results/$label/synthetic-$name.json" $sheets 2>>"$WORK/eval.log"
  done
  while read -r name; do
    [ -n "$name" ] || continue
    boxes=$ROOT/tools/eval/objects/$name.json
    if [ -f "$boxes" ]; then
      objects="--objects $boxes"
    else
      objects=
    fi
    # shellcheck disable=SC2046,SC2086
    "$BIN/stereoretarget-eval" $(cat "$WORK/clips/$name.input") $objects --aspect "$aspect" --methods "$METHODS" \
      --name "$name" --json "$WORK/results/$label/real-$name.json" $sheets 2>>"$WORK/eval.log" ||
      echo "run-suite: $name ($aspect) failed, see $WORK/eval.log" >&2
  done < "$WORK/real.list"
}

while read -r name; do
  [ -n "$name" ] || continue
  prepare_real "$name" > "$WORK/clips/$name.input"
done < "$WORK/real.list"

run_case 4x3 4:3
run_case 21x9 21:9

summ() {  # out title files...
  out=$1 title=$2
  shift 2
  [ $# -gt 0 ] && [ -f "$1" ] || { echo "_no clips_" > "$out"; return 0; }
  "$BIN/stereoretarget-eval" --summarize "$out" --title "$title" "$@"
}
for label in 4x3 21x9; do
  summ "$WORK/syn-$label.md" "Synthetic suite, 16:9 -> ${label%x*}:${label#*x}" "$WORK/results/$label"/synthetic-*.json
  summ "$WORK/real-$label.md" "Real clips, -> ${label%x*}:${label#*x}" "$WORK/results/$label"/real-*.json
done

OUT=${SR_SUITE_RESULTS:-$ROOT/docs/RESULTS.md}
{
  echo "# Results (generated by tools/eval/run-suite.sh; do not edit by hand)"
  echo
  echo "Metrics as defined in docs/EVAL.md. Synthetic clips: stereoretarget-sample, 640x360 per eye, 60 frames,"
  echo "features and disparities from the ground truth. Real clips: ../shared/data/stereo/ (SOURCES.md), videos"
  echo "scaled to 640 px per eye; image pairs are one-frame clips (no CCef_T or jitter); features from the KLT"
  echo "tracker and the block matcher; salient content is the floating run's significance (shape distortion,"
  echo "salient kept) with the texture proxy beside it (\"(texture)\" columns). \"n/a\": undefined for every clip."
  echo "The headline is the first seven columns: what each method does to the objects of the boxes files, which know"
  echo "nothing of the method (the sample's own boxes for synthetic clips, tools/eval/objects/<name>.json for real"
  echo "ones; a real clip without that file, or with \"watched\": false, is left out of them), and jump, the largest"
  echo "mean move of the mesh between two frames. The columns after them are the secondary, significance-weighted figures."
  echo "Contact sheets (the frames where floating bends the objects most, every method's output with the boxes mapped"
  echo "through its mesh): \`tools/eval/run-suite.sh --sheets\` writes them to ${WORK#"$ROOT"/}/sheets/<case>/ (not"
  echo "committed: they show frames of footage that is not ours); for one clip, \`stereoretarget-eval ... --sheets DIR\`."
  echo "Generated $(date -u +%Y-%m-%d) from $(git -C "$ROOT" rev-parse --short HEAD 2>/dev/null || echo unknown)."
  echo
  echo "## 16:9 -> 4:3 (horizontal shrink)"
  echo
  cat "$WORK/syn-4x3.md"
  echo
  cat "$WORK/real-4x3.md"
  echo
  echo "## 16:9 -> 21:9 (vertical shrink)"
  echo
  cat "$WORK/syn-21x9.md"
  echo
  cat "$WORK/real-21x9.md"
} > "$OUT"
echo "run-suite: wrote $OUT"
