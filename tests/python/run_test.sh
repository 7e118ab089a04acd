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

source "$HERE/../../scripts/lib/services.sh"
TMP=$(mktemp -d)
RT_LOG_DIR=$TMP
cleanup() {
  local code=$?
  rt_stop_all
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
rt_start demostore "serving on" "$DEMOSTORE" --listen 127.0.0.1:0 --db "$TMP/demostore.db" \
  --token-file "$TMP/tokens" || fail "demostore did not start"
echo "demostore: serving on $RT_ADDR"

"$PY" "$HERE/tablet_client.py" --store "$RT_ADDR" --token "$TOKEN" --gen-dir "$TMP/stubs" \
  --grpc-python-plugin /usr/bin/grpc_python_plugin
