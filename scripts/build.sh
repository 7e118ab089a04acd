#!/bin/sh
# Installs what is missing, then configures and builds robotteam into build/ (reused between
# runs). Usage: scripts/build.sh [extra cmake -D options]
set -eu
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=RelWithDebInfo "$@" >/dev/null
cmake --build build -j2
