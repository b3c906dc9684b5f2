#!/usr/bin/env bash
# Soak: a long synthetic stream through the whole pipeline
# (decode thread, analysis, window solves, render, x264 + audio mux), then
# checks what the issues promise and prints the figures:
#   every frame comes out (none dropped), no window falls back, no heap
#   allocation in the steady state, and peak RSS within 2 MiB of its value
#   at frame 300.
# What still grows (20000 frames: 1.38 MiB): libavformat's
# Matroska demuxer adds a seek-index entry (24 bytes) for every keyframe
# block it reads, and every audio packet is one: ~0.75 MiB of the heap in
# use here, linear in the stream's duration (heaptrack: av_add_index_entry
# under av_read_frame; max_index_size does not cap this path). The rest is
# the heap's free space and pages touched late.
# Usage: tools/soak.sh [--frames N] [--size WxH] [--method M] [--build DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
frames=20000 size=320x180 method=floating build=build
while [ $# -gt 0 ]; do
  case "$1" in
    --frames) frames=$2; shift 2 ;;
    --size) size=$2; shift 2 ;;
    --method) method=$2; shift 2 ;;
    --build) build=$2; shift 2 ;;
    *) echo "soak: unknown option $1" >&2; exit 2 ;;
  esac
done
work=$build/soak
mkdir -p "$work"
clip=$work/soak_${size}_${frames}.mkv
if [ ! -f "$clip" ]; then
  # A scene cut every 500 frames, a slow pan, audio: every stage is exercised.
  "$build/bin/stereoretarget-sample" -o "$clip" --truth "$work/truth.json" --size "$size" --frames "$frames" \
    --layout sbs --audio --pan 0.5 --cuts $((frames / 500)) --seed 9
fi
start=$(date +%s.%N)
"$build/bin/stereoretarget" -i "$clip" --aspect 4:3 --method "$method" --threads 2 -o "$work/out.mkv" \
  --stats-json "$work/stats.json" --quiet
end=$(date +%s.%N)
python3 - "$work/stats.json" "$frames" "$start" "$end" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
frames = int(sys.argv[2])
wall = float(sys.argv[4]) - float(sys.argv[3])
solver = s.get("solver", {})
growth = s["peak_rss_mib"] - s.get("peak_rss_mib_at_frame_300", float("nan"))
print(f"soak: {s['frames']} of {frames} frames in {wall:.1f} s ({s['frames'] / wall:.1f} fps), method {s['method']}")
print(f"soak: peak RSS {s['peak_rss_mib']:.2f} MiB, at frame 300 {s.get('peak_rss_mib_at_frame_300', -1):.2f} MiB "
      f"(growth {growth:.2f} MiB); steady-state allocations {s['steady_state_allocations']}")
h0, h1 = s.get("heap_at_frame_300"), s.get("heap_at_last_frame")
if h0 and h1:
    print(f"soak: C heap from frame 300 to the last frame: arenas {h0['arena_mib']:.2f} -> {h1['arena_mib']:.2f} MiB, "
          f"in use {h0['in_use_mib']:.2f} -> {h1['in_use_mib']:.2f}, free {h0['free_mib']:.2f} -> {h1['free_mib']:.2f}")
reasons = ", ".join(f"{k[9:]} {v}" for k, v in solver.items() if k.startswith("fallback_") and k != "fallback_windows" and v)
print(f"soak: windows {solver.get('windows', 0)}, fallback windows {solver.get('fallback_windows', 0)} ({reasons}), "
      f"scene cuts {s['scene_cuts']}, decode errors {s['input']['decode_errors']}")
ok = (s["frames"] == frames and solver.get("fallback_windows", 0) == 0 and s["steady_state_allocations"] == 0
      and growth <= 2.0)
print("soak: PASS" if ok else "soak: FAIL")
sys.exit(0 if ok else 1)
PY
