#!/usr/bin/env bash
# Configures and builds into build/ (Ninja, RelWithDebInfo). Extra arguments
# go to cmake, e.g. tools/build.sh -DSR_SANITIZE=ON.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build -G Ninja "$@" >/dev/null
ninja -C build
