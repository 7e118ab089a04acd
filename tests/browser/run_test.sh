#!/bin/bash
# The browser console in a real browser (a CTest test, tests/browser/CMakeLists.txt).
#
#   run_test.sh SCENARIO WORK_DIR RTCTL demostore=BIN trainer=BIN predictor=BIN gateway=BIN
#
# SCENARIO is record-data (open mode; then a store serving TLS, reached through the console
# with --tls-ca), train-build-estop (every service with a token file, the page using an admin's
# and a demonstrator's token) or measure (docs/console.md, "Performance"). Builds the console (clients/web/build.sh),
# starts the four services on free loopback ports with their own temporary folders, then the
# console server, and runs clients/web/dist/browser_test.mjs, which drives Debian's chromium
# (headless, --no-sandbox: it runs as root here) through puppeteer-core and checks what the page
# did through the services' own RPCs. Exits 77 (skipped) when chromium or the console's npm
# packages are not installed (scripts/install-console-deps.sh installs both).
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
WEB=$ROOT/clients/web
fail() { echo "FAIL: $*" >&2; exit 1; }
skip() { echo "SKIPPED: $*" >&2; exit 77; }
[ $# -ge 7 ] || fail "usage: run_test.sh SCENARIO WORK_DIR RTCTL demostore=BIN trainer=BIN predictor=BIN gateway=BIN"
SCENARIO=$1 WORK=$2 RTCTL=$3
shift 3
declare -A BIN=()
for arg in "$@"; do
  name=${arg%%=*}
  path=${arg#*=}
  case "$name" in demostore|trainer|predictor|gateway) ;; *) fail "unknown service $name" ;; esac
  [ -x "$path" ] || fail "$name: $path is not an executable (build it first)"
  BIN[$name]=$path
done
for s in demostore trainer predictor gateway; do [ -n "${BIN[$s]:-}" ] || fail "$s=BINARY is required"; done
[ -x "$RTCTL" ] || fail "$RTCTL is not an executable"

CHROMIUM=${ROBOTTEAM_CHROMIUM:-$(command -v chromium || true)}
[ -n "$CHROMIUM" ] && [ -x "$CHROMIUM" ] || skip "Debian's chromium is not installed (bash scripts/install-console-deps.sh)"
command -v node >/dev/null || skip "node is not installed (bash scripts/install-console-deps.sh)"
[ -d "$WEB/node_modules/puppeteer-core" ] || skip "the console's npm packages are not installed in clients/web/node_modules (bash scripts/install-console-deps.sh)"

bash "$WEB/build.sh" >/dev/null || fail "the console does not build (bash clients/web/build.sh)"

mkdir -p "$WORK"
source "$ROOT/scripts/lib/services.sh"
TMP=$(mktemp -d "$WORK/run.XXXXXX")
RT_LOG_DIR=$TMP
cleanup() {
  local code=$?
  rt_stop_all
  if [ $code -ne 0 ] && [ $code -ne 77 ]; then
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

# start LABEL PATTERN BINARY ARGS...: starts it and sets ADDR from the "PATTERN HOST:PORT" it logs.
start() {
  local label=$1
  rt_start "$@" || fail "$label did not start"
  ADDR=$RT_ADDR
  echo "$label: $ADDR"
}

AUTH=()
STORE_TOKEN=() PRED_TOKEN=() TRAINER_STORE_TOKEN=()
if [ "$SCENARIO" = train-build-estop ]; then
  ADMIN=admin-$RANDOM$RANDOM OPERATOR=operator-$RANDOM$RANDOM DEMONSTRATOR=demo-$RANDOM$RANDOM
  printf '# TOKEN ROLE\n%s admin\n%s operator\n%s demonstrator\n' "$ADMIN" "$OPERATOR" "$DEMONSTRATOR" >"$TMP/tokens"
  AUTH=(--token-file "$TMP/tokens")
  TRAINER_STORE_TOKEN=(--store-token "$ADMIN")
  STORE_TOKEN=(--store-token "$DEMONSTRATOR")
  PRED_TOKEN=(--predictor-token "$DEMONSTRATOR")
  export CONSOLE_TEST_ADMIN=$ADMIN CONSOLE_TEST_OPERATOR=$OPERATOR CONSOLE_TEST_DEMONSTRATOR=$DEMONSTRATOR
fi
mkdir -p "$TMP/trainer" "$TMP/gateway"
start demostore "serving on" "${BIN[demostore]}" --listen 127.0.0.1:0 --db "$TMP/demostore.db" "${AUTH[@]}"
STORE=$ADDR
# The test stops the store itself at its end to see the page name it as down.
export CONSOLE_TEST_STORE_PID=$RT_PID
start trainer "serving on" "${BIN[trainer]}" --listen 127.0.0.1:0 --store "$STORE" --data-dir "$TMP/trainer" "${AUTH[@]}" "${TRAINER_STORE_TOKEN[@]}"
TRAINER=$ADDR
start predictor "serving on" "${BIN[predictor]}" --listen 127.0.0.1:0 --store "$STORE" "${AUTH[@]}" "${STORE_TOKEN[@]}"
PREDICTOR=$ADDR
# --speed 50: a 16-block build runs about 3 s, long enough to pause it and to stop it mid-way.
start gateway "serving on" "${BIN[gateway]}" --listen 127.0.0.1:0 --store "$STORE" --predictor "$PREDICTOR" \
  --data-dir "$TMP/gateway" --speed 50 "${AUTH[@]}" "${STORE_TOKEN[@]}" "${PRED_TOKEN[@]}"
GATEWAY=$ADDR
start console "console serving on" node "$WEB/dist/server.mjs" --listen 127.0.0.1:0 \
  --store "$STORE" --trainer "$TRAINER" --predictor "$PREDICTOR" --gateway "$GATEWAY"
CONSOLE=http://$ADDR

export CONSOLE_TEST_URL=$CONSOLE CONSOLE_TEST_STORE=$STORE CONSOLE_TEST_GATEWAY=$GATEWAY \
  CONSOLE_TEST_TRAINER=$TRAINER CONSOLE_TEST_PREDICTOR=$PREDICTOR CONSOLE_TEST_CHROMIUM=$CHROMIUM CONSOLE_TEST_TMP=$TMP CONSOLE_TEST_RTCTL=$RTCTL
node "$WEB/dist/browser_test.mjs" "$SCENARIO" || fail "the browser test found a failure (see above)"

if [ "$SCENARIO" = record-data ]; then
  echo "== TLS: the console reaches a store that serves TLS with --tls-ca, and not without"
  openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=127.0.0.1 \
    -addext subjectAltName=IP:127.0.0.1 -keyout "$TMP/key.pem" -out "$TMP/cert.pem" >/dev/null 2>&1 \
    || fail "openssl could not make a certificate"
  start demostore-tls "serving on" "${BIN[demostore]}" --listen 127.0.0.1:0 --db "$TMP/tls.db" \
    --tls-cert "$TMP/cert.pem" --tls-key "$TMP/key.pem"
  TLS_STORE=$ADDR
  # call CONSOLE_URL: GetWorkspace through the console, printing the reply (or the error).
  call() {
    node -e 'fetch(process.argv[1] + "/rpc/robotteam.v1.DemonstrationStore/GetWorkspace", {method: "POST",
      headers: {"content-type": "application/json"}, body: JSON.stringify({name: "workspaces/default"})})
      .then((r) => r.text()).then((t) => console.log(t), (e) => console.log(String(e)))' "$1"
  }
  start console-tls "console serving on" node "$WEB/dist/server.mjs" --listen 127.0.0.1:0 \
    --store "$TLS_STORE" --tls-ca "$TMP/cert.pem"
  reply=$(call "http://$ADDR")
  case "$reply" in *'"name":"workspaces/default"'*) echo "  PASS GetWorkspace over TLS: ${reply:0:80}..." ;;
    *) fail "GetWorkspace through the console over TLS: $reply" ;; esac
  start console-plain "console serving on" node "$WEB/dist/server.mjs" --listen 127.0.0.1:0 --store "$TLS_STORE"
  reply=$(call "http://$ADDR")
  case "$reply" in *'"code":"unavailable"'*"store ($TLS_STORE)"*) echo "  PASS without --tls-ca the store is named unreachable: $reply" ;;
    *) fail "a plaintext console to a TLS store: $reply" ;; esac
fi
rt_stop_all
echo "browser console ($SCENARIO): all checks passed"
