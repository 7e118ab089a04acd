#!/bin/bash
# The Python tablet-style client against a real demostore (a CTest test, tests/python/CMakeLists.txt).
#
#   run_test.sh DEMOSTORE_BINARY
#
# Starts demostore on a free loopback port with a fresh database and a token file, then runs
# tablet_client.py with /usr/bin/python3 (Debian's python3-grpcio and python3-protobuf) and the
# demonstrator token: stubs generated at run time, a demonstration submitted and read back. Fails
# with a clear message when Debian's gRPC Python modules or grpc_python_plugin are missing.
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
fail() { echo "FAIL: $*" >&2; exit 1; }
[ $# -eq 1 ] || fail "usage: run_test.sh DEMOSTORE_BINARY"
DEMOSTORE=$1
[ -x "$DEMOSTORE" ] || fail "$DEMOSTORE is not an executable (build it first)"
PY=/usr/bin/python3
[ -x "$PY" ] || fail "$PY not found (Debian package python3)"
"$PY" -c 'import grpc, google.protobuf' 2>/dev/null \
  || fail "$PY cannot import grpc and google.protobuf: install Debian's python3-grpcio and python3-protobuf (scripts/install-deps.sh)"
command -v protoc >/dev/null || fail "protoc not found (Debian package protobuf-compiler)"
[ -x /usr/bin/grpc_python_plugin ] || fail "/usr/bin/grpc_python_plugin not found (Debian package protobuf-compiler-grpc)"

TMP=$(mktemp -d)
PID=
cleanup() {
  local code=$?
  if [ -n "$PID" ]; then
    kill -TERM "$PID" 2>/dev/null || true
    wait "$PID" 2>/dev/null || echo "warning: demostore exited with status $? after SIGTERM" >&2
  fi
  if [ $code -ne 0 ] && [ -f "$TMP/demostore.log" ]; then
    echo "---- demostore.log (last 30 lines)" >&2
    tail -n 30 "$TMP/demostore.log" >&2
  fi
  rm -rf "$TMP"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

TOKEN=tablet-$RANDOM$RANDOM
printf '# TOKEN ROLE\n%s demonstrator\n' "$TOKEN" > "$TMP/tokens"
"$DEMOSTORE" --listen 127.0.0.1:0 --db "$TMP/demostore.db" --token-file "$TMP/tokens" \
  2>"$TMP/demostore.log" &
PID=$!
PORT=
for _ in $(seq 1 200); do
  PORT=$(grep -o 'serving on 127.0.0.1:[0-9]*' "$TMP/demostore.log" | head -n 1 | grep -o '[0-9]*$' || true)
  [ -n "$PORT" ] && break
  kill -0 "$PID" 2>/dev/null || fail "demostore exited before serving"
  sleep 0.05
done
[ -n "$PORT" ] || fail "demostore did not log 'serving on' within 10 s"
echo "demostore: serving on 127.0.0.1:$PORT"

"$PY" "$HERE/tablet_client.py" --store "127.0.0.1:$PORT" --token "$TOKEN" --gen-dir "$TMP/stubs" \
  --grpc-python-plugin /usr/bin/grpc_python_plugin
