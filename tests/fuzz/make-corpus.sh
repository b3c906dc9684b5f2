#!/usr/bin/env bash
# Regenerates the seed corpora of tests/fuzz/corpus/ (small files, committed)
# from the project's own programs: stereoretarget-sample for the clips,
# stereoretarget for the PNG. Deterministic: the sample generator gives the
# same bytes for the same options and seed.
#
#   tests/fuzz/make-corpus.sh [BIN_DIR]    # default build/bin (tools/build.sh)
set -euo pipefail
cd "$(dirname "$0")/../.."
bin=${1:-build/bin}
sample="$bin/stereoretarget-sample"
retarget="$bin/stereoretarget"
[ -x "$sample" ] && [ -x "$retarget" ] || { echo "make-corpus: build first (tools/build.sh): no $sample or $retarget" >&2; exit 1; }

out=tests/fuzz/corpus
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
rm -rf "$out"
mkdir -p "$out/fuzz_options" "$out/fuzz_layout" "$out/fuzz_pipeline"

# --- fuzz_options: one argument per line (fuzz_options.cpp splits on newline).
options() { local name=$1; shift; printf '%s\n' "$@" > "$out/fuzz_options/$name"; }
options basic -i in.mkv --aspect 4:3 -o out.mkv
options size -i in.mkv --size 480x360 --method floating -o out.y4m
options two_inputs -i left.mkv -i right.mkv --in-layout mono --aspect 2.39:1 --out-layout anaglyph-dubois -o -
options all_values -i - --in-layout sbs-half --aspect 21:9 --method fixed --out-layout tab-half --threads 4 \
  --crf 0 --stats-json s.json --export-warp w.json --record r.txt --verify v.txt --quiet --max-memory 512 \
  --protect 0.5-2:10,20,30,40 --protect 0-0:0,0,1,1 --debug-dir d --debug-every 5 --solver-cold --solver-check -o out.nut
options display -i in.mkv --aspect display --fullscreen --no-pace -o display
options v4l2 -i in.mkv --aspect 16:9 --v4l2-format yuyv -o v4l2:/dev/video9
options help --help
options bad_values -i in.mkv --aspect 0:1 --size 31x33 --threads 65 --crf 52 --protect 2-1:1,2,3 -o out.mkv

# --- fuzz_layout: FuzzedDataProvider bytes (fuzz_layout.cpp): integers are
# taken from the end, strings from the front; a few shapes to start from.
printf 'sbs-half\\\x00stereo_layout\\\x00tab\\\x00' > "$out/fuzz_layout/tags"
printf 'STEREO_LAYOUT\\\x00sbs\\\x00\x01\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x80\x07\x00\x00\x38\x04\x00\x00\x01' \
  > "$out/fuzz_layout/stereo3d_sbs"
printf 'mono\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x40\x00\x00\x00\x80\x00\x00\x00\x20\x00\x80\x00\x02' \
  > "$out/fuzz_layout/stereo3d_tab"
printf '\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x80\x00\x40\x00\xff\xff\xff\x7f\x00\x00\x00\x80\x03' \
  > "$out/fuzz_layout/extremes"

# --- fuzz_pipeline: an 8-byte header (fuzz_pipeline.cpp) then a clip.
clip() { local name=$1; shift; "$sample" -o "$tmp/$name" --truth "$tmp/truth.json" --seed 7 "$@" >/dev/null; }
# Eyes of 96x64 (64x48 and 2 frames for the raw y4m: 18 KB) so that most
# targets of the header table give an eye of at least 32x32.
clip sbs.y4m --size 64x48 --frames 2 --layout sbs
clip sbs_audio.mkv --size 96x64 --frames 6 --layout sbs --audio
clip sbs_half.nut --size 96x64 --frames 4 --layout sbs-half
clip tab_audio.mp4 --size 96x64 --frames 4 --layout tab --audio
clip tab_half.mov --size 96x64 --frames 3 --layout tab-half
# The warps' clips have at most 3 frames (kMaxWarpVideoPackets).
clip sbs_audio3.mkv --size 96x64 --frames 3 --layout sbs --audio
clip cut.mkv --size 96x64 --frames 3 --layout sbs --objects 1 --cuts 1 --pan 1.5
"$retarget" -i "$tmp/sbs.y4m" --in-layout sbs --size 64x48 --out-layout same --quiet -o "$tmp/sbs.png"

# header: method out_layout target in_layout flags alloc_lo alloc_hi persistent
seed() {
  local name=$1 clip=$2 header=$3
  { printf "$header"; cat "$tmp/$clip"; } > "$out/fuzz_pipeline/$name"
}
seed linear_y4m sbs.y4m '\x00\x00\x00\x01\x00\x00\x00\x00'
seed floating_y4m_alloc sbs.y4m '\x01\x00\x01\x01\x00\x40\x00\x00'
seed fixed_mkv_audio sbs_audio3.mkv '\x02\x03\x00\x00\x01\x00\x01\x00'
seed linear_mkv_audio_threads sbs_audio.mkv '\x00\x00\x03\x00\x03\x00\x03\x00'
seed letterbox_nut_half sbs_half.nut '\x04\x07\x06\x00\x03\x20\x00\x01'
seed crop_mp4_tab tab_audio.mp4 '\x03\x05\x02\x00\x00\x00\x02\x00'
seed widezoom_mov_tabhalf tab_half.mov '\x06\x02\x04\x00\x01\x80\x00\x00'
seed floating_cut_mkv cut.mkv '\x01\x08\x05\x00\x00\x00\x00\x00'
seed nonlinear_png sbs.png '\x05\x01\x07\x01\x00\x10\x00\x00'
du -sh "$out"/*
