#!/usr/bin/env bash
# Installs the Debian 12 packages the project builds and tests with, only
# those that are missing. Needs root (or sudo).
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git
  libavformat-dev libavcodec-dev libavutil-dev libswscale-dev libswresample-dev
  ffmpeg                 # ffprobe/ffmpeg: tests read outputs back, benchmarks compare
  libeigen3-dev          # the warp solver
  opencv-data            # trained face / upper-body cascades the analysis reads (data only, no OpenCV library)
  nlohmann-json3-dev     # truth, stats and warp-export JSON
  libgtest-dev libbenchmark-dev
  libsdl2-dev            # -o display: the window and the audio device
  xvfb libx11-dev        # the display test: its own X server, screenshots
  clang-14 libclang-rt-14-dev llvm-14  # tools/fuzz.sh: libFuzzer, sanitizers
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
v4l2_vm() {
  # The V4L2 test's qemu VM: qemu, busybox, the kernel headers to build
  # v4l2loopback (tools/v4l2-vm/setup-host.sh installs only what is missing).
  if [ "$(id -u)" -eq 0 ]; then
    sh "$(dirname "$0")/v4l2-vm/setup-host.sh" >/dev/null
  else
    sudo sh "$(dirname "$0")/v4l2-vm/setup-host.sh" >/dev/null
  fi
}
if [ ${#missing[@]} -eq 0 ]; then
  v4l2_vm
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "install-deps: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  SUDO=sudo
fi
echo "install-deps: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
v4l2_vm
