#!/bin/bash
# The simulator end to end, headless: a real demostore, the real window under Xvfb, driven by an
# input script and by synthetic X clicks (xdotool); rtctl then checks what the store received.
#
#   simulator_e2e_test.sh SIMULATOR DEMOSTORE RTCTL
#
# With SIMULATOR_SCREENSHOT_OUT=PATH the mid-build screenshot is also copied to PATH (that is how
# docs/images/simulator.png is made; see docs/simulator.md).
set -euo pipefail
SIMULATOR=$1
DEMOSTORE=$2
RTCTL=$3

for tool in xvfb-run xauth xdotool; do
  command -v "$tool" >/dev/null || { echo "FAIL: $tool is missing: run scripts/install-deps.sh" >&2; exit 1; }
done
# One X server for the whole test, so xdotool and the simulator share it.
if [ -z "${SIMULATOR_UNDER_XVFB:-}" ]; then
  exec env SIMULATOR_UNDER_XVFB=1 xvfb-run -a -s "-screen 0 1280x1024x24 -nolisten tcp" \
    bash "$0" "$@"
fi

source "$(dirname "$0")/../../scripts/lib/services.sh"
DIR=$(mktemp -d)
RT_LOG_DIR=$DIR
SIM_PID=
cleanup() {
  [ -n "$SIM_PID" ] && kill "$SIM_PID" 2>/dev/null && wait "$SIM_PID" 2>/dev/null || true
  rt_stop_all
  rm -rf "$DIR"
}
trap cleanup EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }
# Qt wants a private runtime directory; without one it warns on every start.
export XDG_RUNTIME_DIR=$DIR/xdg
mkdir -m 700 "$XDG_RUNTIME_DIR"

rt_start store "serving on" "$DEMOSTORE" --db "$DIR/x.db" --listen 127.0.0.1:0 ||
  fail "demostore did not start"
STORE=$RT_ADDR
export ROBOTTEAM_STORE=$STORE

# ---- 1. An input script through the window's own handlers: choose the second structure, get
# every kind of refusal on screen, run out of material, fix the layout, build, submit.
cat > "$DIR/structures.jsonl" <<'EOF'
{"structure_id": "s1", "grid": "xxxxx/x...x/xxxxx", "demonstrator": "p1", "source": "SYNTHETIC", "actions": []}
# the target this test builds: three cubes, two cylinders on the outer ones
{"structure_id": "s2", "grid": "xxx../...../.....|o.o../...../....."}
EOF
cat > "$DIR/build.script" <<EOF
key n
expect Target 2 of 2 (s2)
cell 1 0 0
expect Refused: CUBE at (level 1, row 0, col 0): the structure needs a CYLINDER there
cell 0 1 1
expect Refused: CUBE at (level 0, row 1, col 1): the structure has no block there
cell 0 0 2
expect Placed CUBE at (level 0, row 0, col 2) (step 1)
cell 0 0 2
expect Refused: CUBE at (level 0, row 0, col 2): the cell is already filled
key t
cell 1 0 0
expect Refused: CYLINDER at (level 1, row 0, col 0): nothing beneath it yet
button submit
expect Refused: the build is not complete: 1 of 5 blocks placed
cell 1 0 2
expect Placed CYLINDER at (level 1, row 0, col 2) (step 2)
key t
cell 0 0 0
key o
cell 1 0 0
expect Refused: no CYLINDER left in the material area (all 1 used)
screenshot $DIR/simulator.png
key +
expect Refused: the material layout is fixed once building has started
key r
expect Reset
button more CYLINDER
expect Material area: 2 CYLINDER
key x
cell 0 0 2
cell 0 0 0
cell 0 0 1
key u
expect Undone: CUBE at (level 0, row 0, col 1)
key t
cell 1 0 0
button type
cell 0 0 1
key o
cell 1 0 2
expect the structure is complete
key s
expect Stored as demonstrations/
key s
expect Refused: already stored as demonstrations/
quit
EOF
"$SIMULATOR" --structures "$DIR/structures.jsonl" --material 3,1 --demonstrator alice \
  --input-script "$DIR/build.script" --step-ms 25 --screenshot "$DIR/final.png" \
  >"$DIR/sim1.out" 2>&1 || fail "simulator (script) exited $?: $(cat "$DIR/sim1.out")"
grep -q "^simulator: Stored as demonstrations/[0-9]* (5 placements by alice)" "$DIR/sim1.out" \
  || fail "no stored notice: $(cat "$DIR/sim1.out")"

"$RTCTL" export --out "$DIR/export1.jsonl" 2>/dev/null
want='{"structure_id": "s2", "grid": "xxx../...../.....|o.o../...../.....", "demonstrator": "alice", "source": "SIMULATOR", "actions": [{"level": 0, "row": 0, "col": 2, "block": "CUBE"}, {"level": 0, "row": 0, "col": 0, "block": "CUBE"}, {"level": 1, "row": 0, "col": 0, "block": "CYLINDER"}, {"level": 0, "row": 0, "col": 1, "block": "CUBE"}, {"level": 1, "row": 0, "col": 2, "block": "CYLINDER"}]}'
[ "$(cat "$DIR/export1.jsonl")" = "$want" ] \
  || fail "the store holds: $(cat "$DIR/export1.jsonl"), want exactly: $want"

# Screenshots: PNGs of the window's size (888 x 490 for the default workspace).
for f in simulator.png final.png; do
  [ "$(head -c 8 "$DIR/$f" | od -An -tx1 | tr -d ' \n')" = 89504e470d0a1a0a ] || fail "$f is not a PNG"
  size=$(od -An -tu1 -j16 -N8 "$DIR/$f" | tr -s ' ' | sed 's/^ //')
  [ "$size" = "0 0 3 120 0 0 1 234" ] || fail "$f has the wrong size header: $size"
done
if [ -n "${SIMULATOR_SCREENSHOT_OUT:-}" ]; then cp "$DIR/simulator.png" "$SIMULATOR_SCREENSHOT_OUT"; fi

# ---- 2. A store that cannot be reached: the error is on screen, nothing crashes.
cat > "$DIR/unreachable.script" <<'EOF'
cell 0 0 0
key s
expect Store error (press s to retry): UNAVAILABLE
quit
EOF
"$SIMULATOR" --grid 'x..../...../.....' --demonstrator alice --store 127.0.0.1:1 --timeout 1 \
  --input-script "$DIR/unreachable.script" --step-ms 25 >"$DIR/sim2.out" 2>&1 \
  || fail "simulator (unreachable store) exited $?: $(cat "$DIR/sim2.out")"

# ---- 3. Real X events: xdotool clicks the window's cells and buttons and presses keys.
"$SIMULATOR" --grid 'xo.../...../.....' --demonstrator bob --print-layout >"$DIR/layout"
at() { grep "^$1 " "$DIR/layout" | awk '{print $(NF-1), $NF}'; }
"$SIMULATOR" --grid 'xo.../...../.....' --demonstrator bob >"$DIR/sim3.out" 2>&1 &
SIM_PID=$!
WID=$(timeout 10 xdotool search --sync --name '^robotteam simulator$' | head -n 1) || true
[ -n "$WID" ] || fail "no simulator window: $(cat "$DIR/sim3.out")"
for _ in $(seq 1 100); do grep -q 'window .* ready' "$DIR/sim3.out" && break; sleep 0.05; done
# Waits until the simulator has printed a notice containing $1.
saw() {
  for _ in $(seq 1 100); do grep -qF -- "$1" "$DIR/sim3.out" && return 0; sleep 0.05; done
  fail "the simulator never showed \"$1\": $(cat "$DIR/sim3.out")"
}
# shellcheck disable=SC2046
xdotool mousemove --window "$WID" $(at "cell 0 0 1") click 1
saw "Refused: CUBE at (level 0, row 0, col 1): the structure needs a CYLINDER there"
# shellcheck disable=SC2046
xdotool mousemove --window "$WID" $(at "cell 0 0 0") click 1
saw "Placed CUBE at (level 0, row 0, col 0) (step 1)"
xdotool key --window "$WID" t
saw "Placing CYLINDER"
# shellcheck disable=SC2046
xdotool mousemove --window "$WID" $(at "cell 0 0 1") click 1
saw "Placed CYLINDER at (level 0, row 0, col 1) (step 2)"
# shellcheck disable=SC2046
xdotool mousemove --window "$WID" $(at "button submit") click 1
saw "Stored as demonstrations/"
xdotool key --window "$WID" q
for _ in $(seq 1 100); do kill -0 "$SIM_PID" 2>/dev/null || break; sleep 0.05; done
kill -0 "$SIM_PID" 2>/dev/null && fail "q did not end the simulator"
wait "$SIM_PID" || fail "simulator (xdotool) exited $?: $(cat "$DIR/sim3.out")"
SIM_PID=

"$RTCTL" export --demonstrator bob --out "$DIR/bob.jsonl" 2>/dev/null
want_bob='{"grid": "xo.../...../.....", "demonstrator": "bob", "source": "SIMULATOR", "actions": [{"level": 0, "row": 0, "col": 0, "block": "CUBE"}, {"level": 0, "row": 0, "col": 1, "block": "CYLINDER"}]}'
[ "$(cat "$DIR/bob.jsonl")" = "$want_bob" ] || fail "bob's demonstrations: $(cat "$DIR/bob.jsonl"), want: $want_bob"
count=$("$RTCTL" --json stats | grep -o '"demonstrations":"[0-9]*"' | sed -n '1s/[^0-9]//gp')
[ "$count" = 2 ] || fail "the store holds $count demonstrations, want 2"

echo "3 passed, 0 failed"
