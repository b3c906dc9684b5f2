#!/usr/bin/env bash
# Installs what is missing, builds, generates the sample stereo clip and
# retargets it from 16:9 to 4:3 per eye.
set -euo pipefail
cd "$(dirname "$0")/.."
tools/install-deps.sh
tools/build.sh
mkdir -p demo
build/bin/stereoretarget-sample -o demo/sample_sbs.mkv --truth demo/sample_truth.json \
  --size 640x360 --frames 150 --layout sbs --objects 3 --pan 1.5 --audio --seed 1
build/bin/stereoretarget -i demo/sample_sbs.mkv --aspect 4:3 --method linear \
  -o demo/retargeted_4x3_sbs.mkv --stats-json demo/stats.json --export-warp demo/warp.jsonl
cat <<MSG

Input : $(pwd)/demo/sample_sbs.mkv   (640x360 per eye, side by side, with audio)
Output: $(pwd)/demo/retargeted_4x3_sbs.mkv   (480x360 per eye, side by side)
Stats : $(pwd)/demo/stats.json   Warps: $(pwd)/demo/warp.jsonl
Play it:  ffplay demo/retargeted_4x3_sbs.mkv      (or: mpv demo/retargeted_4x3_sbs.mkv)
Pipe it:  build/bin/stereoretarget -i demo/sample_sbs.mkv --aspect 4:3 -o - --quiet | ffplay -
MSG
