#!/bin/bash
# Runs the robotteam services that exist locally, without Docker, in the foreground; Ctrl-C or
# SIGTERM stops them all. Build first (scripts/build.sh).
#
#   deploy/run-local.sh [DATA_DIR]      # default: ./robotteam-data
# Each service keeps its default loopback port; set ROBOTTEAM_<SERVICE>_LISTEN etc. to change.
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${1:-robotteam-data}
mkdir -p "$DATA"
PIDS=()
stop() { kill -TERM "${PIDS[@]}" 2>/dev/null || true; wait; }
trap stop EXIT INT TERM
build/services/demostore/demostore --db "$DATA/demostore.db" &
PIDS+=($!)
wait
