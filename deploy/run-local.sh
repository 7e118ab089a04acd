#!/bin/bash
# Runs the robotteam services locally, without Docker, in the foreground: demostore, trainer,
# predictor, gateway, in that order, each started only once the one before it is serving (its
# log says so and `rtctl health` says SERVING; for the predictor, which is NOT_SERVING until a
# model has been promoted, an answer is enough). Ctrl-C or SIGTERM stops them all (gateway first, demostore last); so does any of them
# exiting on its own. Build first (scripts/build.sh).
#
#   deploy/run-local.sh [DATA_DIR]      # default: ./robotteam-data
#
# DATA_DIR holds demostore.db, trainer/ (the trainer's --data-dir) and logs/ (one log a service).
# A service whose binary is not built is skipped with a message. Environment:
#   ROBOTTEAM_<SERVICE>_LISTEN   where a service listens (default 127.0.0.1:50051 ... 50054);
#                                the others are pointed at it; every other ROBOTTEAM_<SERVICE>_*
#                                variable reaches the service as usual (docs/operations.md)
#   ROBOTTEAM_BUILD_DIR          the build folder (default: build)
#   ROBOTTEAM_TOKEN_FILE         a `TOKEN ROLE` file: every service gets --token-file
#   ROBOTTEAM_SERVICE_TOKEN      the admin token trainer, predictor and gateway send to the
#                                services they call (needed with ROBOTTEAM_TOKEN_FILE)
#   ROBOTTEAM_START_TIMEOUT      seconds to wait for each service's health (default 30)
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${1:-robotteam-data}
BUILD=${ROBOTTEAM_BUILD_DIR:-build}
TIMEOUT=${ROBOTTEAM_START_TIMEOUT:-30}
RTCTL=$BUILD/clients/rtctl/rtctl
mkdir -p "$DATA/logs" "$DATA/trainer"

if [ -n "${ROBOTTEAM_TOKEN_FILE:-}" ]; then
  [ -r "$ROBOTTEAM_TOKEN_FILE" ] || { echo "run-local: cannot read $ROBOTTEAM_TOKEN_FILE" >&2; exit 2; }
  export ROBOTTEAM_DEMOSTORE_TOKEN_FILE=$ROBOTTEAM_TOKEN_FILE ROBOTTEAM_TRAINER_TOKEN_FILE=$ROBOTTEAM_TOKEN_FILE \
    ROBOTTEAM_PREDICTOR_TOKEN_FILE=$ROBOTTEAM_TOKEN_FILE ROBOTTEAM_GATEWAY_TOKEN_FILE=$ROBOTTEAM_TOKEN_FILE
  [ -n "${ROBOTTEAM_SERVICE_TOKEN:-}" ] \
    || echo "run-local: warning: ROBOTTEAM_TOKEN_FILE without ROBOTTEAM_SERVICE_TOKEN: calls between services will be refused" >&2
fi
if [ -n "${ROBOTTEAM_SERVICE_TOKEN:-}" ]; then
  # Each service reads the token for the services it calls from its own variable.
  export ROBOTTEAM_TRAINER_STORE_TOKEN=$ROBOTTEAM_SERVICE_TOKEN \
    ROBOTTEAM_PREDICTOR_STORE_TOKEN=$ROBOTTEAM_SERVICE_TOKEN \
    ROBOTTEAM_GATEWAY_STORE_TOKEN=$ROBOTTEAM_SERVICE_TOKEN \
    ROBOTTEAM_GATEWAY_PREDICTOR_TOKEN=$ROBOTTEAM_SERVICE_TOKEN
fi

STORE=${ROBOTTEAM_DEMOSTORE_LISTEN:-127.0.0.1:50051}
TRAINER=${ROBOTTEAM_TRAINER_LISTEN:-127.0.0.1:50052}
PREDICTOR=${ROBOTTEAM_PREDICTOR_LISTEN:-127.0.0.1:50053}
GATEWAY=${ROBOTTEAM_GATEWAY_LISTEN:-127.0.0.1:50054}
# Where a client reaches an address a service listens on (0.0.0.0 and [::] mean this machine).
reach() {
  case "$1" in
    0.0.0.0:*) echo "127.0.0.1:${1##*:}" ;;
    \[::\]:*) echo "[::1]:${1##*:}" ;;
    *) echo "$1" ;;
  esac
}

PIDS=()
NAMES=()
STOPPING=0
stop() {
  [ $STOPPING = 1 ] && return
  STOPPING=1
  local i
  for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do
    kill -TERM "${PIDS[$i]}" 2>/dev/null || true
    # One at a time, in reverse order: each drains (--shutdown-grace) before the next goes.
    local waited=0
    while kill -0 "${PIDS[$i]}" 2>/dev/null && [ $waited -lt 200 ]; do sleep 0.1; waited=$((waited + 1)); done
    if kill -0 "${PIDS[$i]}" 2>/dev/null; then
      echo "run-local: ${NAMES[$i]} did not stop within 20 s; killing it" >&2
      kill -KILL "${PIDS[$i]}" 2>/dev/null || true
    fi
    wait "${PIDS[$i]}" 2>/dev/null || true
    echo "run-local: stopped ${NAMES[$i]}"
  done
}
trap stop EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# healthy NAME ADDRESS OFFSET: has this run of the service logged "serving on" (its log past byte
# OFFSET; a port held by another process never gets that far) and, when rtctl is built, does the
# address answer SERVING in health? The predictor is NOT_SERVING until a model has been promoted
# (a fresh store has none), so for it an answer of NOT_SERVING (rtctl's exit 1) is enough.
healthy() {
  tail -c +$(($3 + 1)) "$DATA/logs/$1.log" 2>/dev/null | grep -q "serving on [^ ]* (" || return 1
  [ -x "$RTCTL" ] || return 0
  local flag=$1 code=0
  [ "$flag" = demostore ] && flag=store
  "$RTCTL" "--$flag" "$(reach "$2")" health "$flag" >/dev/null 2>&1 || code=$?
  if [ "$code" = 1 ] && [ "$1" = predictor ]; then
    NOTE=" (NOT_SERVING until a model is promoted)"
    return 0
  fi
  return $code
}

# start NAME ADDRESS ARGS...: starts build/services/NAME/NAME listening on ADDRESS, logging to
# DATA/logs/NAME.log, and waits until it is SERVING; returns 1 (skipped) when it is not built.
start() {
  local name=$1 address=$2
  shift 2
  local binary=$BUILD/services/$name/$name
  if [ ! -x "$binary" ]; then
    echo "run-local: skipping $name: $binary is not built (scripts/build.sh builds it)"
    return 1
  fi
  local log=$DATA/logs/$name.log
  local offset
  offset=$(stat -c %s "$log" 2>/dev/null || echo 0)
  "$binary" --listen "$address" "$@" 2>>"$log" &
  PIDS+=($!)
  NAMES+=("$name")
  local pid=$! deadline=$((SECONDS + TIMEOUT))
  NOTE=""
  until healthy "$name" "$address" "$offset"; do
    if ! kill -0 "$pid" 2>/dev/null; then
      echo "run-local: $name exited at start; the end of $log:" >&2
      tail -n 20 "$log" >&2
      exit 1
    fi
    if [ $SECONDS -ge $deadline ]; then
      echo "run-local: $name is not SERVING after $TIMEOUT s; the end of $log:" >&2
      tail -n 20 "$log" >&2
      exit 1
    fi
    sleep 0.1
  done
  printf 'run-local: %-10s serving on %-22s log %s%s\n' "$name" "$address" "$log" "$NOTE"
}

[ -x "$RTCTL" ] || echo "run-local: $RTCTL is not built: waiting for each service's log line only, not its health"
start demostore "$STORE" --db "$DATA/demostore.db" \
  || { echo "run-local: demostore is required" >&2; exit 1; }
start trainer "$TRAINER" --store "$(reach "$STORE")" --data-dir "$DATA/trainer" || true
start predictor "$PREDICTOR" --store "$(reach "$STORE")" || true
start gateway "$GATEWAY" --store "$(reach "$STORE")" --predictor "$(reach "$PREDICTOR")" \
  --data-dir "$DATA/gateway" || true

echo "run-local: ${#PIDS[@]} services running (${NAMES[*]}); Ctrl-C stops them"
# Until a signal arrives or a service exits on its own (which stops the rest).
set +e
wait -n "${PIDS[@]}"
code=$?
set -e
for i in "${!PIDS[@]}"; do
  if ! kill -0 "${PIDS[$i]}" 2>/dev/null; then
    echo "run-local: ${NAMES[$i]} exited (status $code); stopping the others. The end of $DATA/logs/${NAMES[$i]}.log:" >&2
    tail -n 20 "$DATA/logs/${NAMES[$i]}.log" >&2
  fi
done
exit 1
