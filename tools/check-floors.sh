#!/bin/sh
# The floors of the source tree, from the bottom: platform/ (what faces the
# OS, and the value types every floor shares), solver/ (the energy and its
# solver), runtime/ (the engine), io/ (libav, SDL2, V4L2 adapters, on the
# base types only), tools/ (the programs and the command-line application).
# A file includes only its own floor and the floors below it (io/ only
# platform/). Prints every include that runs up a floor and exits 1.
#
# The command-line application (APP: options, the file pipeline, the sinks,
# the decode stage, the warp export, the frame hashes) still sits in
# runtime/; it is judged as the tools floor it belongs to. KNOWN holds the
# engine's includes that still run up a floor; an entry that no longer
# matches an include is an error too, so the list only shrinks.
#   tools/check-floors.sh [SOURCE_DIR]
set -eu
root=${1:-$(cd "$(dirname "$0")/.." && pwd)}
cd "$root"
APP="options file_pipeline output_sink decode_stage warp_export frame_hash"
KNOWN="
runtime/analysis/debug_images.cpp io/video_writer.h
"
floor_of() {  # path -> floor
  f=${1%%/*}
  if [ "$f" = runtime ]; then
    base=${1#runtime/}
    base=${base%.*}
    for a in $APP; do [ "$base" = "$a" ] && f=tools; done
  fi
  echo "$f"
}
allowed() {  # floor of the file, floor of the include
  case "$1:$2" in
    platform:platform) return 0 ;;
    solver:platform | solver:solver) return 0 ;;
    runtime:platform | runtime:solver | runtime:runtime) return 0 ;;
    io:platform | io:io) return 0 ;;
  esac
  return 1
}
bad=0
found=$(mktemp)
trap 'rm -f "$found"' EXIT
for top in platform solver runtime io; do
  find "$top" \( -name '*.h' -o -name '*.cpp' -o -name '*.c' \) | sort | while read -r file; do
    floor=$(floor_of "$file")
    [ "$floor" = tools ] && continue
    sed -n 's/^#include "\([a-z_]*\/[^"]*\)".*/\1/p' "$file" | while read -r include; do
      case ${include%%/*} in platform | solver | runtime | io | tools) ;; *) continue ;; esac
      allowed "$floor" "$(floor_of "$include")" && continue
      echo "$file $include" >> "$found"
    done
  done
done
while read -r file include; do
  if printf '%s\n' "$KNOWN" | grep -qx "$file $include"; then continue; fi
  echo "check-floors: $file includes $include: that runs up a floor"
  bad=1
done < "$found"
printf '%s\n' "$KNOWN" | while read -r file include; do
  [ -n "$file" ] || continue
  grep -qx "$file $include" "$found" || { echo "check-floors: stale entry in KNOWN: $file $include"; exit 1; }
done || bad=1
exit $bad
