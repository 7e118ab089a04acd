#!/bin/bash
# Replicas behind the balancer, on loopback (a CTest test, tests/deploy/CMakeLists.txt): starts
# deploy/run-replicas.sh (a PostgreSQL cluster of its own, two demostores on it, nginx in front of
# them and of two predictors, a trainer) on free ports, then checks:
#   1. demonstrations imported through the balancer are read back, all of them, through each
#      demostore replica directly;
#   2. a model trained and promoted through the balancer is served by each predictor replica,
#      asked directly;
#   3. one demostore killed (SIGKILL) in the middle of a load of single submits from 4 clients
#      through the balancer (calls in flight on it), sent on the product's channel
#      (services/common/client.h, tests/deploy/replica_load.cc), costs retries inside that
#      channel, never an error, and loses nothing: every acknowledged submit is read back from
#      the surviving replica, and the store holds exactly as many as were acknowledged (a
#      retried submit is not stored twice); the command the script prints for the dead replica
#      starts it again, and it reads the same 380;
#   4. after the kill the predictors' model watch (through the balancer) still works: a second
#      promoted model reaches both; a predictor killed between calls is skipped by the balancer
#      (the next predictions through it all succeed, and the balancer answered none of them 502,
#      so not even rtctl's channel had to retry).
# Skipped (77), saying why, without nginx or a PostgreSQL server.
#
#   replicas_test.sh SOURCE_DIR BUILD_DIR
set -euo pipefail
SRC=$1
BUILD=$2
RTCTL=$BUILD/clients/rtctl/rtctl
command -v nginx >/dev/null || [ -x /usr/sbin/nginx ] || { echo "SKIP: nginx is not installed (apt-get install nginx)"; exit 77; }
ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 \
  || { echo "SKIP: no PostgreSQL server installed (no /usr/lib/postgresql/*/bin/initdb; apt-get install postgresql)"; exit 77; }
fail() { echo "FAIL: $*" >&2; exit 1; }
checks=0

# Under /tmp and open to others: as root, the cluster in it belongs to the postgres user.
TMP=$(mktemp -d /tmp/robotteam-replicas.XXXXXX)
chmod 755 "$TMP"
PID=
AGAIN=
cleanup() {
  if [ -n "$AGAIN" ]; then kill -TERM "$AGAIN" 2>/dev/null || true; wait "$AGAIN" || true; fi
  if [ -n "$PID" ] && kill -0 "$PID" 2>/dev/null; then kill -TERM "$PID"; wait "$PID" || true; fi
  [ -n "${KEEP_TMP:-}" ] || rm -rf "$TMP"
}
trap cleanup EXIT
read -r P_STORE P_TRAINER P_PREDICTOR P_GATEWAY P_S1 P_S2 P_P1 P_P2 < <(/usr/bin/python3 -c '
import socket
socks = [socket.socket() for _ in range(8)]
for s in socks: s.bind(("127.0.0.1", 0))
print(*[s.getsockname()[1] for s in socks])')
STORE=127.0.0.1:$P_STORE PREDICTOR=127.0.0.1:$P_PREDICTOR
S1=127.0.0.1:$P_S1 S2=127.0.0.1:$P_S2 P1=127.0.0.1:$P_P1 P2=127.0.0.1:$P_P2
export ROBOTTEAM_BUILD_DIR=$BUILD ROBOTTEAM_DEMOSTORE_LISTEN=$STORE \
  ROBOTTEAM_TRAINER_LISTEN=127.0.0.1:$P_TRAINER ROBOTTEAM_PREDICTOR_LISTEN=$PREDICTOR \
  ROBOTTEAM_GATEWAY_LISTEN=127.0.0.1:$P_GATEWAY ROBOTTEAM_REPLICAS_STORE="$S1 $S2" \
  ROBOTTEAM_REPLICAS_PREDICTOR="$P1 $P2"
export ROBOTTEAM_STORE=$STORE ROBOTTEAM_PREDICTOR=$PREDICTOR ROBOTTEAM_TRAINER=127.0.0.1:$P_TRAINER

started=$SECONDS
bash "$SRC/deploy/run-replicas.sh" "$TMP/data" >"$TMP/out" 2>&1 &
PID=$!
for _ in $(seq 1 600); do
  grep -q "processes running" "$TMP/out" && break
  kill -0 "$PID" 2>/dev/null || fail "run-replicas.sh exited: $(cat "$TMP/out")"
  sleep 0.1
done
grep -q "processes running" "$TMP/out" || fail "run-replicas.sh did not start within 60 s: $(cat "$TMP/out")"
cat "$TMP/out"
echo "(started in $((SECONDS - started)) s)"
pid_of() { sed -n "s/^run-replicas: $1 *serving on .* pid \([0-9]*\) .*/\1/p" "$TMP/out"; }
DS1_PID=$(pid_of demostore-1)
P2_PID=$(pid_of predictor-2)
[ -n "$DS1_PID" ] && [ -n "$P2_PID" ] || fail "no pids in: $(cat "$TMP/out")"
grep -q "listen $STORE http2;" "$TMP/data/nginx/nginx.conf" || fail "the balancer does not listen on $STORE"

echo "== 1. imported through the balancer, read back through each demostore replica"
"$RTCTL" synth --out "$TMP/in.jsonl" --structures 40 --per-structure 2 --seed 5 2>/dev/null
out=$("$RTCTL" import "$TMP/in.jsonl")
[ "$out" = "stored 80 demonstrations from $TMP/in.jsonl (0 already there)" ] || fail "import said: $out"
for replica in "$S1" "$S2"; do
  "$RTCTL" --store "$replica" export --out "$TMP/export.jsonl" 2>/dev/null || fail "export from $replica"
  diff <(sort "$TMP/in.jsonl") <(sort "$TMP/export.jsonl") >/dev/null \
    || fail "$replica's export differs from what was imported through the balancer"
  echo "ok: $replica holds the 80 demonstrations"
done
checks=$((checks + 1))

# serving_on ADDRESS MODEL: until the predictor replica at ADDRESS serves MODEL (20 s at most).
serving_on() {
  local got=""
  for _ in $(seq 1 200); do
    got=$("$RTCTL" --predictor "$1" serving 2>&1 || true)
    [[ "$got" == *"$2"* ]] && return 0
    sleep 0.1
  done
  fail "predictor $1 serves '$got', want $2"
}
train() {
  "$RTCTL" train --network per-cell --epochs 2 --seed "$1" --wait --promote >"$TMP/train.out" 2>&1 \
    || fail "train: $(cat "$TMP/train.out")"
  grep -q "SUCCEEDED  model $2" "$TMP/train.out" || fail "train said: $(cat "$TMP/train.out")"
}

echo "== 2. a model promoted through the balancer is served by each predictor replica"
train 1 models/1
for replica in "$P1" "$P2"; do serving_on "$replica" models/1; echo "ok: $replica serves models/1"; done
checks=$((checks + 1))

echo "== 3. demostore-1 (pid $DS1_PID) killed in the middle of 300 submits through the balancer (4 clients)"
"$RTCTL" synth --out "$TMP/load.jsonl" --structures 150 --per-structure 2 --seed 6 2>/dev/null
LOAD=$BUILD/tests/deploy/replica_load
[ -x "$LOAD" ] || fail "$LOAD is not built (cmake --build build --target replica_load)"
"$LOAD" --store "$STORE" --file "$TMP/load.jsonl" --acked "$TMP/acked.txt" \
  --kill-pid "$DS1_PID" --kill-after 100 >"$TMP/load.out" 2>&1 \
  || fail "the load had errors: $(cat "$TMP/load.out")"
summary=$(tail -n 1 "$TMP/load.out")
# The retries are the channel's, unseen by the load: the balancer's access log has the attempts
# it answered with HTTP 502 (the replica died under them), which the channel sent again.
retried=$(grep -c 'SubmitDemonstration HTTP/2.0" http=502 ' "$TMP/data/nginx/access.log" || true)
echo "load: $summary; attempts answered 502 by the balancer and sent again: $retried"
[[ "$summary" == "acked 300 errors 0 killed 1 "* ]] || fail "load: $(cat "$TMP/load.out")"
kill -0 "$DS1_PID" 2>/dev/null && fail "demostore-1 still runs"
for _ in $(seq 1 50); do grep -q "demostore-1 exited" "$TMP/out" && break; sleep 0.1; done
grep -q "demostore-1 exited (status 137); the balancer sends its calls to the other demostore replicas (1 left)" \
  "$TMP/out" || fail "run-replicas.sh did not report the kill: $(tail -n 3 "$TMP/out")"
kill -0 "$PID" 2>/dev/null || fail "run-replicas.sh stopped when one replica died: $(tail "$TMP/out")"
[ "$(cut -d' ' -f2 "$TMP/acked.txt" | sort -u | wc -l)" = 300 ] || fail "acknowledged names are not 300 distinct ones"
/usr/bin/python3 "$SRC/tests/deploy/replica_verify.py" --store "$S2" --acked "$TMP/acked.txt" \
  --gen-dir "$TMP/stubs" >"$TMP/verify.out" 2>&1 || fail "read back from $S2: $(cat "$TMP/verify.out")"
[ "$(tail -n 1 "$TMP/verify.out")" = "verified 300 missing 0" ] || fail "verify: $(cat "$TMP/verify.out")"
"$RTCTL" --store "$S2" export --out "$TMP/all.jsonl" 2>/dev/null
[ "$(wc -l <"$TMP/all.jsonl")" = 380 ] \
  || fail "$S2 holds $(wc -l <"$TMP/all.jsonl") demonstrations, want 80 + 300 acknowledged"
echo "ok: 300 acknowledged, 300 read back from $S2, 380 stored in all"
# The command the script prints brings demostore-1 back, and it reads the same database.
restart=$(sed -n "s|^run-replicas: (this script does not restart it; by hand, from $SRC: \(.*\)2>>.*)$|\1|p" "$TMP/out")
[ -n "$restart" ] || fail "no restart command for demostore-1: $(tail -n 3 "$TMP/out")"
(cd "$SRC" && eval "exec $restart" 2>"$TMP/demostore-1-again.log") &
AGAIN=$!
for _ in $(seq 1 100); do "$RTCTL" --store "$S1" health store >/dev/null 2>&1 && break; sleep 0.1; done
"$RTCTL" --store "$S1" export --out "$TMP/again.jsonl" 2>/dev/null || fail "demostore-1 again: $(cat "$TMP/demostore-1-again.log")"
[ "$(wc -l <"$TMP/again.jsonl")" = 380 ] || fail "demostore-1 started again holds $(wc -l <"$TMP/again.jsonl")"
echo "ok: demostore-1 started again with the printed command holds the 380 too"
checks=$((checks + 1))

echo "== 4. with demostore-1 gone: a new model reaches both predictors; predictor-2 killed"
train 2 models/2
for replica in "$P1" "$P2"; do serving_on "$replica" models/2; echo "ok: $replica serves models/2"; done
kill -KILL "$P2_PID"
GRID=$(sed -n '1s/.*"grid": *"\([^"]*\)".*/\1/p' "$TMP/in.jsonl")
for i in $(seq 1 10); do
  "$RTCTL" predict "$GRID" >"$TMP/predict.out" 2>&1 || fail "predict $i through the balancer: $(cat "$TMP/predict.out")"
done
grep -q "models/2" <("$RTCTL" serving) || fail "the balancer's predictor does not serve models/2"
bad=$(grep -c 'PredictNext HTTP/2.0" http=502 ' "$TMP/data/nginx/access.log" || true)
[ "$bad" = 0 ] || fail "the balancer answered $bad predictions 502 after predictor-2 died"
echo "ok: 10 predictions through the balancer after predictor-2 died, none answered 502"
checks=$((checks + 1))

kill -TERM "$AGAIN"
wait "$AGAIN" || fail "demostore-1 started again exited with $? on SIGTERM"
AGAIN=
kill -TERM "$PID"
code=0
for _ in $(seq 1 300); do kill -0 "$PID" 2>/dev/null || break; sleep 0.1; done
kill -0 "$PID" 2>/dev/null && fail "run-replicas.sh still runs 30 s after SIGTERM"
wait "$PID" || code=$?
PID=
[ "$code" = 143 ] || fail "run-replicas.sh exited with $code after SIGTERM, want 143: $(tail "$TMP/out")"
grep -q "stopped postgres" "$TMP/out" || fail "PostgreSQL was not stopped: $(tail "$TMP/out")"
"$RTCTL" --store "$STORE" health store >/dev/null 2>&1 && fail "the balancer still answers"
echo "$checks passed, 0 failed (in $((SECONDS - started)) s)"
