#!/bin/bash
# The main job: installs what is missing, builds, then tells the paper's whole story on loopback
# with a fresh SQLite file, and stops every service it started (also when interrupted):
#
#   1. start the four services (demostore, trainer, predictor, gateway);
#   2. generate demonstrations of 300 structures by 50 human-like synthetic people (and 50
#      unseen test structures) and submit them through the store; a file with a bad line is
#      refused whole;
#   3. train on the store's replay stream (Algorithm 2) with a live progress bar: the default
#      search for a model that sees the build's history and who is building; it is registered
#      with its metrics and promoted; the predictor loads it;
#   4. evaluate on the 50 unseen structures: the paper's table beside ours, the simple rules
#      (the best one fitted on the training data) and the ceilings of what any predictor could
#      reach;
#   5. plan an unseen structure as person p07 would (the plan as a sequence of grids);
#   6. build it with the simulated robot team, progress from the gateway's event stream, the map
#      from the overhead camera's frames;
#   7. write the pictures (plan, training curve, the final workspace as the camera sees it) and
#      print a one-screen summary.
#
# Environment: ROBOTTEAM_OUT (output folder, default out/run-TIMESTAMP), ROBOTTEAM_PORT_BASE
# (default 50051: store, trainer +1, predictor +2, gateway +3), ROBOTTEAM_EPOCHS (epochs of every
# candidate; default: each candidate's own). ROBOTTEAM_CONSOLE=1 also builds and starts the browser
# console (docs/console.md) on ROBOTTEAM_CONSOLE_LISTEN (default 127.0.0.1:8080) right after the
# services, so the story can be watched there, and keeps everything running at the end until
# Ctrl-C.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/build.sh --main  # only the services and rtctl: no tests or benchmarks

OUT=${ROBOTTEAM_OUT:-out/run-$(date +%Y%m%d-%H%M%S)}
BASE=${ROBOTTEAM_PORT_BASE:-50051}
EPOCHS_FLAG=${ROBOTTEAM_EPOCHS:+--epochs $ROBOTTEAM_EPOCHS}
mkdir -p "$OUT"
RTCTL=build/clients/rtctl/rtctl
export ROBOTTEAM_STORE=127.0.0.1:$BASE
export ROBOTTEAM_TRAINER=127.0.0.1:$((BASE + 1))
export ROBOTTEAM_PREDICTOR=127.0.0.1:$((BASE + 2))
export ROBOTTEAM_GATEWAY=127.0.0.1:$((BASE + 3))
START=$(date +%s)

source scripts/lib/services.sh
RT_LOG_DIR=$OUT
trap rt_stop_all EXIT
trap 'rt_stop_all; exit 130' INT TERM

# start NAME ADDRESS BINARY ARGS...: starts a service and waits until it serves.
start() {
  local name=$1 address=$2; shift 2
  if ! rt_start "$name" "serving on" "$@" --listen "$address"; then
    if grep -q "cannot listen on $address" "$OUT/$name.log"; then
      echo "error: $address is taken; ROBOTTEAM_PORT_BASE (now $BASE) moves the four ports" >&2
    fi
    exit 1
  fi
}

echo "== 1. starting the services (logs in $OUT)"
start demostore "$ROBOTTEAM_STORE" build/services/demostore/demostore --db "$OUT/demostore.db"
start trainer "$ROBOTTEAM_TRAINER" build/services/trainer/trainer --store "$ROBOTTEAM_STORE" \
  --data-dir "$OUT/trainer"
start predictor "$ROBOTTEAM_PREDICTOR" build/services/predictor/predictor --store "$ROBOTTEAM_STORE"
start gateway "$ROBOTTEAM_GATEWAY" build/services/gateway/gateway --store "$ROBOTTEAM_STORE" \
  --predictor "$ROBOTTEAM_PREDICTOR" --data-dir "$OUT/gateway" --speed 200
"$RTCTL" health store trainer gateway
CONSOLE=""
if [ "${ROBOTTEAM_CONSOLE:-0}" = 1 ]; then
  ./scripts/install-console-deps.sh --no-browser  # node, npm and the console's npm packages
  bash clients/web/build.sh >/dev/null
  CONSOLE=${ROBOTTEAM_CONSOLE_LISTEN:-127.0.0.1:8080}
  # It reads the services' addresses from the ROBOTTEAM_* variables above.
  rt_start console "console serving on" node clients/web/dist/server.mjs --listen "$CONSOLE" ||
    exit 1
  echo "console: http://$CONSOLE (open it to watch the rest)"
fi

echo
echo "== 2. demonstrations of 300 structures by 50 synthetic people"
"$RTCTL" synth --out "$OUT/demos.jsonl" --test-out "$OUT/unseen.jsonl" --structures 300 \
  --test-structures 50 --demonstrators 50 --per-structure 3 --seed 7
"$RTCTL" import "$OUT/demos.jsonl"
head -n 4 "$OUT/demos.jsonl" > "$OUT/bad.jsonl"
echo '{"grid": "...../..x../.....|...../..o../.....", "demonstrator": "p99", "source": "SIMULATOR", "actions": [{"level": 1, "row": 1, "col": 2, "block": "CYLINDER"}, {"level": 0, "row": 1, "col": 2, "block": "CUBE"}]}' >> "$OUT/bad.jsonl"
if "$RTCTL" import "$OUT/bad.jsonl" 2>"$OUT/bad.err"; then
  echo "error: a file with a bad line was accepted" >&2
  exit 1
fi
echo "a file with a bad line is refused whole: $(cat "$OUT/bad.err")"
"$RTCTL" stats | head -n 4

echo
echo "== 3. training on the store's replay stream (the default search, held-out structures for validation)"
# The history-aware, personalised kind with the default settings: the trainer searches its
# default candidates (docs/results.md); ROBOTTEAM_EPOCHS, when set, applies to every candidate.
# shellcheck disable=SC2086
"$RTCTL" train $EPOCHS_FLAG --seed 7 --input history --person-embedding 8 --wait --promote \
  --curve "$OUT/training-curve.png" | tee "$OUT/train.txt"
MODEL=$(grep -o 'model models/[0-9]*' "$OUT/train.txt" | head -n 1 | cut -d' ' -f2)
for _ in $(seq 1 100); do
  if "$RTCTL" serving | grep -q "$MODEL"; then break; fi
  sleep 0.1
done
"$RTCTL" health predictor

echo
echo "== 4. evaluation on the 50 unseen structures"
"$RTCTL" eval --model "$MODEL" --reference --ceilings-synth-seed 7 "$OUT/unseen.jsonl" |
  tee "$OUT/evaluation.txt"

echo
echo "== 5. a plan for an unseen structure"
# The first unseen structure of 10 blocks or more that the material area can supply (12 cubes
# and 12 cylinders lie there; docs/robots.md).
GRID=$(awk '{
  if (!match($0, /"grid": *"[^"]*"/)) next
  g = substr($0, RSTART, RLENGTH); sub(/^"grid": *"/, "", g); sub(/"$/, "", g)
  x = gsub(/x/, "x", g); o = gsub(/o/, "o", g)
  if (x <= 12 && o <= 12 && x + o >= 10) { print g; exit } }' "$OUT/unseen.jsonl")
"$RTCTL" plan "$GRID" --as p07 --png "$OUT/plan.png" | tee "$OUT/plan.txt"

echo
echo "== 6. building it with the simulated robot team"
"$RTCTL" build "$GRID" --wait | tee "$OUT/build.txt"
sleep 0.5  # one more camera frame after the last placement
"$RTCTL" camera frame --annotate --out "$OUT/workspace-camera.png"
"$RTCTL" --json status > "$OUT/status.json"

echo
echo "== summary ($(( $(date +%s) - START )) s)"
TOP1=$(grep '^top-1 state accuracy' "$OUT/evaluation.txt" | awk '{print $NF}')
RULE=$(grep '^best_rule_top1' "$OUT/evaluation.txt" | awk '{print $NF}')
ROW=$(grep '^row_major_top1' "$OUT/evaluation.txt" | awk '{print $NF}')
CEILING=$(grep '^ceiling_person_top1' "$OUT/evaluation.txt" | awk '{print $NF}')
echo "demonstrations:    $(wc -l < "$OUT/demos.jsonl") of 300 structures by 50 people, stored in $OUT/demostore.db"
echo "model:             $MODEL (trained on the store's replay stream, promoted, served)"
echo "unseen top-1:      $TOP1 (paper 75.6 %; best fitted ordering rule $RULE, bottom-up row-major $ROW; best any predictor knowing the person could do $CEILING)"
echo "plan:              $GRID ($(grep -c '^[0-9]*: p=' "$OUT/plan.txt" || true) rows of steps)"
echo "build:             $(grep -o 'jobs/[0-9]*  BUILD  [A-Z]*' "$OUT/build.txt")"
grep 'construction\|makespan' "$OUT/build.txt" | sed 's/^ */                   /'
echo "pictures:          $OUT/plan.png"
echo "                   $OUT/training-curve.png"
echo "                   $OUT/workspace-camera.png"
echo "logs:              $OUT/*.log"
if [ -n "$CONSOLE" ]; then
  echo "console:           http://$CONSOLE (the services and the console keep running; Ctrl-C stops them)"
  wait
fi
