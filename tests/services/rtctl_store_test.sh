#!/bin/bash
# rtctl import/export against a real demostore process. Usage: rtctl_store_test.sh DEMOSTORE RTCTL
set -euo pipefail
DEMOSTORE=$1
RTCTL=$2
source "$(dirname "$0")/../../scripts/lib/services.sh"
DIR=$(mktemp -d)
RT_LOG_DIR=$DIR
cleanup() {
  rt_stop_all
  rm -rf "$DIR"
}
trap cleanup EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }

rt_start demostore "serving on" "$DEMOSTORE" --db "$DIR/store.db" --listen 127.0.0.1:0 ||
  fail "demostore did not start"
export ROBOTTEAM_STORE=$RT_ADDR

"$RTCTL" synth --out "$DIR/in.jsonl" --structures 300 --per-structure 2 --seed 3 2>/dev/null
out=$("$RTCTL" import "$DIR/in.jsonl")
[ "$out" = "stored 600 demonstrations from $DIR/in.jsonl (0 already there)" ] || fail "import said: $out"

"$RTCTL" export --out "$DIR/out.jsonl" 2>/dev/null
diff <(sort "$DIR/in.jsonl") <(sort "$DIR/out.jsonl") >/dev/null || fail "export differs from import"

# Line 3 repeats a block: the whole file is refused, naming line 3 and the step.
head -n 2 "$DIR/in.jsonl" > "$DIR/bad.jsonl"
echo '{"grid": "xx.../...../.....", "demonstrator": "p1", "source": "SIMULATOR", "actions": [{"level": 0, "row": 0, "col": 0, "block": "CUBE"}, {"level": 0, "row": 0, "col": 0, "block": "CUBE"}]}' >> "$DIR/bad.jsonl"
tail -n 2 "$DIR/in.jsonl" >> "$DIR/bad.jsonl"
set +e
err=$("$RTCTL" import "$DIR/bad.jsonl" 2>&1 >/dev/null)
code=$?
set -e
[ "$code" = 4 ] || fail "bad file: exit code $code, want 4 ($err)"
echo "$err" | grep -q "line 3: step 2: CUBE at (level 0, row 0, col 0): the cell is already filled" \
  || fail "bad file: message was: $err"
count=$("$RTCTL" --json stats | grep -o '"demonstrations":"[0-9]*"' | sed -n '1s/[^0-9]//gp')
[ "$count" = 600 ] || fail "store holds $count demonstrations after the refused file, want 600"

echo "1 passed, 0 failed"
