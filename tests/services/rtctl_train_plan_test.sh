#!/bin/bash
# rtctl (and the tablet front end) against real demostore, trainer, predictor and gateway
# processes: train --wait --promote streams progress to the end and registers the model with its
# metrics; the predictor picks it up; plan --json builds the structure exactly; an invalid
# structure is exit code 4 with the reason; build --wait builds an unseen structure with the
# simulated team and status shows it; the tablet builds one by hand and it lands in the store.
# Usage: rtctl_train_plan_test.sh DEMOSTORE TRAINER PREDICTOR GATEWAY RTCTL TABLET
set -euo pipefail
DEMOSTORE=$1 TRAINER=$2 PREDICTOR=$3 GATEWAY=$4 RTCTL=$5 TABLET=$6
source "$(dirname "$0")/../../scripts/lib/services.sh"
source "$(dirname "$0")/../util/grids.sh"
DIR=$(mktemp -d)
RT_LOG_DIR=$DIR
cleanup() {
  rt_stop_all
  rm -rf "$DIR"
}
trap cleanup EXIT
fail() { echo "FAIL: $*" >&2; for l in "$DIR"/*.log; do echo "== $l"; tail -20 "$l"; done >&2; exit 1; }

# Starts a service on an ephemeral port; sets RT_ADDR.
start() {
  local name=$1; shift
  rt_start "$name" "serving on" "$@" --listen 127.0.0.1:0 || fail "$name did not start"
}
start store "$DEMOSTORE" --db "$DIR/store.db"
export ROBOTTEAM_STORE=$RT_ADDR

# A kernel path that does not exist, or that this CPU lacks, stops a service at start.
if ROBOTTEAM_NN_KERNELS=sse "$TRAINER" --store "$ROBOTTEAM_STORE" --data-dir "$DIR/bad" \
  --listen 127.0.0.1:0 2>"$DIR/bad.log"; then
  fail "the trainer started with ROBOTTEAM_NN_KERNELS=sse"
fi
grep -q "ROBOTTEAM_NN_KERNELS=sse: not one of auto, avx512, avx2, portable" "$DIR/bad.log" ||
  fail "no reason for a bad ROBOTTEAM_NN_KERNELS: $(cat "$DIR/bad.log")"
if ! grep -qw avx512f /proc/cpuinfo; then
  if ROBOTTEAM_NN_KERNELS=avx512 "$PREDICTOR" --store "$ROBOTTEAM_STORE" --listen 127.0.0.1:0 \
    2>"$DIR/bad.log"; then
    fail "the predictor started on AVX-512 kernels without AVX-512"
  fi
  grep -q "this CPU lacks AVX-512F" "$DIR/bad.log" || fail "no reason: $(cat "$DIR/bad.log")"
fi

# This trainer runs the AVX2 kernels (the other services' tests take the widest the CPU has).
ROBOTTEAM_NN_KERNELS=avx2 start trainer "$TRAINER" --store "$ROBOTTEAM_STORE" \
  --data-dir "$DIR/trainer"
grep -q "network kernels: avx2" "$DIR/trainer.log" || fail "the trainer does not say its kernels"
export ROBOTTEAM_TRAINER=$RT_ADDR
start predictor "$PREDICTOR" --store "$ROBOTTEAM_STORE"
export ROBOTTEAM_PREDICTOR=$RT_ADDR
start gateway "$GATEWAY" --store "$ROBOTTEAM_STORE" --predictor "$ROBOTTEAM_PREDICTOR" \
  --data-dir "$DIR/gateway" --speed 2000
export ROBOTTEAM_GATEWAY=$RT_ADDR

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

GRID=$(sed -n '1s/.*"grid": *"\([^"]*\)".*/\1/p' "$DIR/test.jsonl")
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
# An unseen structure the material area (12 cubes, 12 cylinders) can supply.
BUILD_GRID=$(rt_buildable_grid "$DIR/test.jsonl")
[ -n "$BUILD_GRID" ] || fail "no buildable unseen structure"
"$RTCTL" build "$BUILD_GRID" --wait >"$DIR/build.out" 2>"$DIR/build.err" ||
  fail "build: $(cat "$DIR/build.out" "$DIR/build.err")"
grep -q "BUILD  SUCCEEDED" "$DIR/build.out" || fail "build said: $(cat "$DIR/build.out")"
"$RTCTL" --json status | grep -q "\"construction_grid\":\"$BUILD_GRID\"" ||
  fail "status does not show the built structure"

# The camera's frame, and the markers found in it by rtctl alone (a fixed point: docs/design.md).
"$RTCTL" camera frame --out "$DIR/frame.png" 2>/dev/null || fail "camera frame"
"$RTCTL" --json camera locate "$DIR/frame.png" --annotate "$DIR/annotated.png" >"$DIR/locate.json" \
  2>/dev/null || fail "camera locate: $(cat "$DIR/locate.json")"
for id in 0 1 2 3 4 5; do
  grep -q "{\"id\":$id,\"x\":" "$DIR/locate.json" || fail "marker $id not found: $(head -c 300 "$DIR/locate.json")"
done
grep -q '"heading_deg"' "$DIR/locate.json" || fail "no headings"
[ -s "$DIR/annotated.png" ] || fail "no annotated image"

# The tablet, by hand: a two-block row, with one refused placement on the way.
"$RTCTL" reset >/dev/null
printf 'fetch CUBE\nplace 1 0 0\nplace 0 0 0\nfetch CUBE\nplace 0 0 1\n' |
  "$TABLET" manual --grid "xx.../...../....." --as p42 >"$DIR/tablet.out" ||
  fail "tablet: $(cat "$DIR/tablet.out")"
grep -q "refused" "$DIR/tablet.out" || fail "the invalid placement was not refused"
grep -q "SUBMITTED" "$DIR/tablet.out" || fail "tablet: $(cat "$DIR/tablet.out")"
"$RTCTL" --json demos list --demonstrator p42 | grep -q '"source":"AR_TABLET"' ||
  fail "the tablet's demonstration is not in the store"
echo "ok"
