# shellcheck shell=bash
# Starting robotteam services (or the console) from a bash script, waiting until each serves, and
# stopping them all again. Sourced, not run, by scripts/run.sh, scripts/bench-vs-pytorch.sh and
# the shell tests:
#
#   source "$ROOT/scripts/lib/services.sh"
#   RT_LOG_DIR=$DIR                                 # each one's stderr goes to $RT_LOG_DIR/LABEL.log
#   trap rt_stop_all EXIT
#   rt_start demostore "serving on" build/services/demostore/demostore --db "$DIR/store.db" \
#     --listen 127.0.0.1:0 || fail "..."
#   export ROBOTTEAM_STORE=$RT_ADDR                 # the loopback address it logged
#
# rt_start LABEL PATTERN COMMAND ARGS...
#   Runs COMMAND ARGS in the background (stderr to $RT_LOG_DIR/LABEL.log) and waits until its log
#   has PATTERN (an extended regular expression), a space and an address ending in :PORT
#   ("demostore serving on 127.0.0.1:50051", "console serving on http://0.0.0.0:8080"; with
#   --listen 127.0.0.1:0, PORT is the one the kernel chose). Then sets RT_PORT, RT_ADDR
#   (127.0.0.1:PORT, so a service bound to every interface is reached on loopback) and RT_PID,
#   and returns 0. When the process exits first, or after RT_START_SECONDS (default 10): prints
#   "error: LABEL did not start ..." with the last 20 lines of its log on stderr and returns 1
#   (the process, if still running, is stopped with the rest).
# rt_stop_all
#   Sends SIGTERM to everything rt_start started, gives each up to 15 s to finish (a service
#   drains its calls), then kills what is left with a warning; also warns of a non-zero exit.
#   Forgets them, so a second call does nothing.
# rt_track LABEL PID
#   Adds a process started otherwise to those rt_stop_all stops.

RT_LOG_DIR=${RT_LOG_DIR:-.}
RT_START_SECONDS=${RT_START_SECONDS:-10}
RT_PIDS=()
RT_NAMES=()

rt_track() {
  RT_NAMES+=("$1")
  RT_PIDS+=("$2")
}

rt_start() {
  local label=$1 pattern=$2
  shift 2
  local log=$RT_LOG_DIR/$label.log
  "$@" 2>"$log" &
  local pid=$!
  rt_track "$label" "$pid"
  local port="" tries=$((RT_START_SECONDS * 20)) why="did not log '$pattern' within $RT_START_SECONDS s"
  for _ in $(seq 1 "$tries"); do
    port=$(grep -oE "$pattern +[^ ]*:[0-9]+" "$log" 2>/dev/null | head -n 1 |
      grep -oE '[0-9]+$' || true)
    [ -n "$port" ] && break
    if ! kill -0 "$pid" 2>/dev/null; then
      why="exited before serving"
      break
    fi
    sleep 0.05
  done
  if [ -z "$port" ]; then
    echo "error: $label did not start ($why); the end of $log:" >&2
    tail -n 20 "$log" >&2
    return 1
  fi
  # shellcheck disable=SC2034  # for the caller
  RT_PORT=$port RT_ADDR=127.0.0.1:$port RT_PID=$pid
}

rt_stop_all() {
  local i pid waited code
  for pid in "${RT_PIDS[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for i in "${!RT_PIDS[@]}"; do
    pid=${RT_PIDS[$i]}
    waited=0
    while kill -0 "$pid" 2>/dev/null && [ "$waited" -lt 150 ]; do
      sleep 0.1
      waited=$((waited + 1))
    done
    if kill -0 "$pid" 2>/dev/null; then
      echo "warning: ${RT_NAMES[$i]} did not stop within 15 s of SIGTERM; killing it" >&2
      kill -KILL "$pid" 2>/dev/null || true
    fi
    code=0
    wait "$pid" 2>/dev/null || code=$?
    # 127: not this shell's child any more (already waited for).
    if [ "$code" -ne 0 ] && [ "$code" -ne 127 ]; then
      echo "warning: ${RT_NAMES[$i]} exited with status $code" >&2
    fi
  done
  RT_PIDS=()
  RT_NAMES=()
}
