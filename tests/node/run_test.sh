#!/bin/bash
# The independent Node.js client against the real services (a CTest test, tests/node/CMakeLists.txt).
#
#   run_test.sh WORK_DIR demostore=BINARY [trainer=BINARY] [predictor=BINARY] [gateway=BINARY]
#
# Installs the client's npm packages from the committed package-lock.json into WORK_DIR (npm ci;
# skipped when WORK_DIR already holds exactly that lock file's packages), starts each service
# given, in dependency order, on a free loopback port with its own temporary folder, then runs
# reflect_call.mjs against all of them: every service must be listed by reflection, describable,
# SERVING in health, and answer one read-only call made with JSON. Then a second demostore with a
# token file shows that a call without a token is refused and one with a token is served. Stops
# every service it started; fails on any failure, and when node or npm is missing.
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
fail() { echo "FAIL: $*" >&2; exit 1; }
[ $# -ge 2 ] || fail "usage: run_test.sh WORK_DIR demostore=BINARY [trainer=BINARY] ..."
WORK=$1
shift
declare -A BIN=()
for arg in "$@"; do
  name=${arg%%=*}
  path=${arg#*=}
  case "$name" in demostore|trainer|predictor|gateway) ;; *) fail "unknown service $name" ;; esac
  [ -x "$path" ] || fail "$name: $path is not an executable (build it first: cmake --build build)"
  BIN[$name]=$path
done
[ -n "${BIN[demostore]:-}" ] || fail "demostore=BINARY is required (every other service needs it)"

# ---- node and the npm packages
command -v node >/dev/null || fail "node is not installed: this test needs Node.js >= 18 and npm"
command -v npm >/dev/null || fail "npm is not installed: this test needs Node.js >= 18 and npm"
major=$(node -p 'process.versions.node.split(".")[0]')
[ "$major" -ge 18 ] || fail "Node.js $(node --version) is too old: @grpc/grpc-js needs >= 18"

mkdir -p "$WORK"
cp "$HERE/package.json" "$HERE/package-lock.json" "$HERE/reflect_call.mjs" "$WORK/"
STAMP=$WORK/node_modules/.robotteam-package-lock.json
if ! cmp -s "$WORK/package-lock.json" "$STAMP"; then
  echo "== npm ci in $WORK"
  start=$SECONDS
  # --ignore-scripts: none of the packages needs an install script (protobufjs's only checks its
  # own version). Quiet: errors only (npm's "added N packages" summary goes to stdout).
  (cd "$WORK" && npm ci --ignore-scripts --no-audit --no-fund --prefer-offline --loglevel=error \
    >/dev/null) \
    || fail "npm ci failed (the npm registry or its cache must be reachable)"
  cp "$WORK/package-lock.json" "$STAMP"
  echo "npm ci took $((SECONDS - start)) s"
else
  echo "== npm packages already installed in $WORK (same package-lock.json)"
fi

# ---- the services
source "$HERE/../../scripts/lib/services.sh"
TMP=$(mktemp -d)
RT_LOG_DIR=$TMP
cleanup() {
  local code=$?
  rt_stop_all
  if [ $code -ne 0 ]; then
    for log in "$TMP"/*.log; do
      [ -f "$log" ] || continue
      echo "---- $(basename "$log") (last 30 lines)" >&2
      tail -n 30 "$log" >&2
    done
  fi
  rm -rf "$TMP"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# start_service LABEL BINARY ARGS...: starts it on 127.0.0.1:0 and sets ADDR to the address it
# logged ("<name> serving on 127.0.0.1:PORT").
start_service() {
  local label=$1 binary=$2
  shift 2
  rt_start "$label" "serving on" "$binary" --listen 127.0.0.1:0 "$@" || fail "$label did not start"
  ADDR=$RT_ADDR
  echo "$label: serving on $ADDR (log $TMP/$label.log)"
}

TARGETS=()
echo "== starting the services (open mode, loopback, free ports)"
mkdir -p "$TMP/demostore"
start_service demostore "${BIN[demostore]}" --db "$TMP/demostore/demostore.db"
STORE=$ADDR
TARGETS+=("DemonstrationStore=$STORE")
if [ -n "${BIN[trainer]:-}" ]; then
  mkdir -p "$TMP/trainer"
  start_service trainer "${BIN[trainer]}" --store "$STORE" --data-dir "$TMP/trainer"
  TARGETS+=("Trainer=$ADDR")
fi
PREDICTOR=""
if [ -n "${BIN[predictor]:-}" ]; then
  start_service predictor "${BIN[predictor]}" --store "$STORE"
  PREDICTOR=$ADDR
  TARGETS+=("Predictor=$ADDR")
fi
if [ -n "${BIN[gateway]:-}" ]; then
  [ -n "$PREDICTOR" ] || fail "gateway given without predictor (gateway needs --predictor)"
  start_service gateway "${BIN[gateway]}" --store "$STORE" --predictor "$PREDICTOR"
  TARGETS+=("RobotGateway=$ADDR")
fi
for s in trainer predictor gateway; do
  [ -n "${BIN[$s]:-}" ] || echo "note: $s not given (this tree has no $s target yet), so it is not checked"
done

# The predictor is NOT_SERVING in health until a model has been promoted (services/predictor/
# main.cc), and this fresh store has none: its health must answer, NOT_SERVING is accepted.
echo "== reflect_call.mjs ${TARGETS[*]}"
(cd "$WORK" && node reflect_call.mjs --timeout 10 --not-serving-ok Predictor "${TARGETS[@]}") \
  || fail "the Node client found a failure (see above)"

echo "== bearer tokens: a demostore with a token file"
TOKEN=node-test-$RANDOM$RANDOM
printf '# TOKEN ROLE\n%s demonstrator\n' "$TOKEN" > "$TMP/tokens"
mkdir -p "$TMP/demostore-auth"
start_service demostore-auth "${BIN[demostore]}" --db "$TMP/demostore-auth/demostore.db" \
  --token-file "$TMP/tokens"
(cd "$WORK" && node reflect_call.mjs --timeout 10 --token "$TOKEN" "DemonstrationStore=$ADDR") \
  || fail "the Node client with a token found a failure (see above)"

rt_stop_all
echo "node client: all checks passed"
