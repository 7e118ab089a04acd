#!/bin/sh
# Installs what is missing, then configures and builds robotteam into build/ (reused between
# runs). Usage: scripts/build.sh [--main] [extra cmake -D options]
#   --main  only what the main job (scripts/run.sh) runs: the four services and rtctl (which
#           draws the pictures), not the test binaries, fuzz targets, benchmarks, the simulator
#           or the tablet front end. Without it, everything (what scripts/test.sh needs).
set -eu
cd "$(dirname "$0")/.."
targets=""
if [ "${1:-}" = "--main" ]; then
  shift
  targets="--target demostore trainer predictor gateway rtctl"
fi
./scripts/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=RelWithDebInfo "$@" >/dev/null
# shellcheck disable=SC2086
cmake --build build -j2 $targets
