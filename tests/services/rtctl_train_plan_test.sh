#!/bin/bash
# rtctl train and plan against real demostore, trainer and predictor processes:
# train --wait --promote streams progress to the end and registers the model with its metrics;
# the predictor picks it up; plan --json builds the structure exactly; an invalid structure is
# exit code 4 with the reason.
# Usage: rtctl_train_plan_test.sh DEMOSTORE TRAINER PREDICTOR RTCTL
set -euo pipefail
DEMOSTORE=$1 TRAINER=$2 PREDICTOR=$3 RTCTL=$4
DIR=$(mktemp -d)
PIDS=()
cleanup() {
  for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
  for p in "${PIDS[@]}"; do wait "$p" 2>/dev/null || true; done
  rm -rf "$DIR"
}
trap cleanup EXIT
fail() { echo "FAIL: $*" >&2; for l in "$DIR"/*.log; do echo "== $l"; tail -20 "$l"; done >&2; exit 1; }

# Starts a service on an ephemeral port; sets PORT.
start() {
  local name=$1; shift
  "$@" --listen 127.0.0.1:0 2>"$DIR/$name.log" &
  PIDS+=($!)
  for _ in $(seq 1 200); do
    PORT=$(grep -o 'serving on 127.0.0.1:[0-9]*' "$DIR/$name.log" | grep -o '[0-9]*$' || true)
    [ -n "$PORT" ] && return
    sleep 0.05
  done
  fail "$name did not start"
}
start store "$DEMOSTORE" --db "$DIR/store.db"
export ROBOTTEAM_STORE=127.0.0.1:$PORT
start trainer "$TRAINER" --store "$ROBOTTEAM_STORE" --data-dir "$DIR/trainer"
export ROBOTTEAM_TRAINER=127.0.0.1:$PORT
start predictor "$PREDICTOR" --store "$ROBOTTEAM_STORE"
export ROBOTTEAM_PREDICTOR=127.0.0.1:$PORT

"$RTCTL" synth --out "$DIR/train.jsonl" --test-out "$DIR/test.jsonl" --structures 40 \
  --test-structures 5 --demonstrators 8 --per-structure 2 --seed 5 2>/dev/null
"$RTCTL" import "$DIR/train.jsonl" >/dev/null

"$RTCTL" train --epochs 4 --test-fraction 0.1 --wait --promote --curve "$DIR/curve.png" \
  >"$DIR/train.out" 2>"$DIR/progress.err" || fail "train: $(cat "$DIR/train.out" "$DIR/progress.err")"
grep -q "SUCCEEDED  model models/1" "$DIR/train.out" || fail "train said: $(cat "$DIR/train.out")"
grep -q "round 0 epoch 4/4" "$DIR/progress.err" || fail "no live progress: $(cat "$DIR/progress.err")"
[ -s "$DIR/curve.png" ] || fail "no training curve"
"$RTCTL" --json models list | grep -q '"training_job":"trainingJobs/1"' || fail "model not registered"
"$RTCTL" --json models list | grep -q '"top_k_accuracy":\[' || fail "model has no metrics"

for _ in $(seq 1 100); do
  "$RTCTL" serving | grep -q "models/1" && break
  sleep 0.1
done
"$RTCTL" health store trainer predictor >/dev/null || fail "not every service is serving"

GRID=$(head -n 1 "$DIR/test.jsonl" | sed 's/.*"grid": *"\([^"]*\)".*/\1/')
"$RTCTL" --json plan "$GRID" >"$DIR/plan.json" || fail "plan failed"
"$RTCTL" plan "$GRID" --png "$DIR/plan.png" >"$DIR/plan.txt" 2>/dev/null || fail "plan (grids) failed"
grep -q "^1: p=" "$DIR/plan.txt" || fail "plan printed no grids: $(cat "$DIR/plan.txt")"
[ -s "$DIR/plan.png" ] || fail "no plan picture"
# The plan's actions, scored back, must be a complete valid build (ScorePlan checks every step).
BLOCKS=$(grep -o '"level"' "$DIR/plan.json" | wc -l)
WANT=$(echo "$GRID" | tr -cd 'xo' | wc -c)
[ "$BLOCKS" = "$WANT" ] || fail "plan has $BLOCKS steps for $WANT blocks"

set +e
err=$("$RTCTL" plan "...../...../.....|x..../...../....." 2>&1 >/dev/null)
code=$?
set -e
[ "$code" = 4 ] || fail "invalid structure: exit code $code, want 4 ($err)"
echo "$err" | grep -q "nothing beneath it" || fail "invalid structure: $err"
echo "ok"
