#!/bin/bash
# The main job: installs what is missing, builds, then runs the system's story end to end on
# loopback with a fresh SQLite file, and stops every service it started (also when interrupted).
#
# Today's story (it grows as the services land): start the demonstration store; generate 900
# demonstrations of 300 structures by 50 synthetic people; import them through the store's
# all-or-nothing batch RPC; show that a file with one bad line is refused whole with the line and
# the step named; print the store's statistics; export everything and check it round-trips.
#
# Environment: ROBOTTEAM_OUT (output folder, default out/run-TIMESTAMP), ROBOTTEAM_STORE_PORT
# (default 50051).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/build.sh

OUT=${ROBOTTEAM_OUT:-out/run-$(date +%Y%m%d-%H%M%S)}
PORT=${ROBOTTEAM_STORE_PORT:-50051}
mkdir -p "$OUT"
RTCTL=build/clients/rtctl/rtctl
export ROBOTTEAM_STORE=127.0.0.1:$PORT

PIDS=()
stop_all() {
  for pid in "${PIDS[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for pid in "${PIDS[@]}"; do wait "$pid" 2>/dev/null || true; done
  PIDS=()
}
trap stop_all EXIT
trap 'stop_all; exit 130' INT TERM

echo "== starting the demonstration store on $ROBOTTEAM_STORE (database $OUT/demostore.db)"
build/services/demostore/demostore --db "$OUT/demostore.db" --listen "$ROBOTTEAM_STORE" \
  2>"$OUT/demostore.log" &
PIDS+=($!)
for _ in $(seq 1 100); do
  if "$RTCTL" health store >/dev/null 2>&1; then break; fi
  sleep 0.1
done
"$RTCTL" health store

echo "== generating demonstrations"
"$RTCTL" synth --out "$OUT/demos.jsonl" --test-out "$OUT/unseen.jsonl" --structures 300 \
  --test-structures 50 --demonstrators 50 --per-structure 3 --seed 7

echo "== importing them"
"$RTCTL" import "$OUT/demos.jsonl"

echo "== a file with one bad line is refused whole"
head -n 4 "$OUT/demos.jsonl" > "$OUT/bad.jsonl"
echo '{"grid": "...../..x../.....|...../..o../.....", "demonstrator": "p99", "source": "SIMULATOR", "actions": [{"level": 1, "row": 1, "col": 2, "block": "CYLINDER"}, {"level": 0, "row": 1, "col": 2, "block": "CUBE"}]}' >> "$OUT/bad.jsonl"
if "$RTCTL" import "$OUT/bad.jsonl"; then
  echo "error: the bad file was accepted" >&2
  exit 1
fi

echo "== statistics"
"$RTCTL" stats

echo "== export round trip"
"$RTCTL" export --out "$OUT/export.jsonl"
if diff <(sort "$OUT/demos.jsonl") <(sort "$OUT/export.jsonl") >/dev/null; then
  echo "export equals the imported file (up to order): $(wc -l < "$OUT/export.jsonl") lines"
else
  echo "error: export differs from the import" >&2
  exit 1
fi

echo
echo "== summary"
echo "output folder:  $OUT"
echo "database:       $OUT/demostore.db"
echo "store log:      $OUT/demostore.log"
