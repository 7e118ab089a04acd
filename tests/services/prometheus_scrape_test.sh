#!/bin/bash
# Debian's Prometheus scrapes the four services during a short story, and its query API sees the
# counts; promtool accepts every endpoint's text. Usage:
#   prometheus_scrape_test.sh DEMOSTORE TRAINER PREDICTOR GATEWAY RTCTL
# Skipped (77), saying why, when prometheus or promtool is not installed.
set -euo pipefail
DEMOSTORE=$1 TRAINER=$2 PREDICTOR=$3 GATEWAY=$4 RTCTL=$5
for tool in prometheus promtool; do
  command -v "$tool" >/dev/null || { echo "SKIP: $tool not installed (apt-get install prometheus)"; exit 77; }
done
source "$(dirname "$0")/../../scripts/lib/services.sh"
source "$(dirname "$0")/../util/grids.sh"
DIR=$(mktemp -d)
RT_LOG_DIR=$DIR
cleanup() {
  rt_stop_all
  rm -rf "$DIR"
}
trap cleanup EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }

# Free loopback ports: bound by the kernel's choice, then let go.
read -r P_STORE P_TRAINER P_PREDICTOR P_GATEWAY M_STORE M_TRAINER M_PREDICTOR M_GATEWAY P_PROM < <(
  /usr/bin/python3 -c '
import socket
socks = [socket.socket() for _ in range(9)]
for s in socks: s.bind(("127.0.0.1", 0))
print(" ".join(str(s.getsockname()[1]) for s in socks))')

# start NAME BINARY ARGS...: waits for its "serving on" line.
start() {
  local name=$1; shift
  rt_start "$name" "serving on" "$@" || fail "$name did not start"
}
start demostore "$DEMOSTORE" --db "$DIR/store.db" --listen 127.0.0.1:$P_STORE \
  --metrics-listen 127.0.0.1:$M_STORE
start trainer "$TRAINER" --store 127.0.0.1:$P_STORE --data-dir "$DIR/trainer" \
  --listen 127.0.0.1:$P_TRAINER --metrics-listen 127.0.0.1:$M_TRAINER
start predictor "$PREDICTOR" --store 127.0.0.1:$P_STORE --listen 127.0.0.1:$P_PREDICTOR \
  --metrics-listen 127.0.0.1:$M_PREDICTOR
start gateway "$GATEWAY" --store 127.0.0.1:$P_STORE --predictor 127.0.0.1:$P_PREDICTOR \
  --data-dir "$DIR/gateway" --camera none --speed 2000 --listen 127.0.0.1:$P_GATEWAY \
  --metrics-listen 127.0.0.1:$M_GATEWAY

cat >"$DIR/prometheus.yml" <<YML
global:
  scrape_interval: 1s
scrape_configs:
  - job_name: robotteam
    static_configs:
      - targets: ['127.0.0.1:$M_STORE', '127.0.0.1:$M_TRAINER', '127.0.0.1:$M_PREDICTOR', '127.0.0.1:$M_GATEWAY']
YML
prometheus --config.file="$DIR/prometheus.yml" --storage.tsdb.path="$DIR/tsdb" \
  --web.listen-address=127.0.0.1:$P_PROM >"$DIR/prometheus.log" 2>&1 &
rt_track prometheus $!

# The story: data in, read back, statistics, each service asked once.
export ROBOTTEAM_STORE=127.0.0.1:$P_STORE ROBOTTEAM_TRAINER=127.0.0.1:$P_TRAINER
export ROBOTTEAM_PREDICTOR=127.0.0.1:$P_PREDICTOR ROBOTTEAM_GATEWAY=127.0.0.1:$P_GATEWAY
"$RTCTL" synth --out "$DIR/in.jsonl" --structures 20 --per-structure 2 --seed 5 2>/dev/null
"$RTCTL" import "$DIR/in.jsonl" >/dev/null
"$RTCTL" stats >/dev/null
"$RTCTL" stats >/dev/null
"$RTCTL" status >/dev/null
"$RTCTL" serving >/dev/null 2>&1 || true   # NOT_FOUND before any model: counted too
# A short training job (its epochs' samples/s) and a build with its model (builds and robots).
"$RTCTL" train --epochs 2 --wait --promote >"$DIR/train.out" 2>&1 || fail "train: $(cat "$DIR/train.out")"
for _ in $(seq 1 100); do
  "$RTCTL" serving 2>/dev/null | grep -q "models/1" && break
  sleep 0.1
done
# A structure the material area (12 cubes, 12 cylinders) can supply.
BUILD_GRID=$(rt_buildable_grid "$DIR/in.jsonl")
[ -n "$BUILD_GRID" ] || fail "no buildable structure in the synthetic data"
"$RTCTL" build "$BUILD_GRID" --wait >"$DIR/build.out" 2>&1 || fail "build: $(cat "$DIR/build.out")"

for port in $M_STORE $M_TRAINER $M_PREDICTOR $M_GATEWAY; do
  /usr/bin/python3 -c "import urllib.request,sys; sys.stdout.write(urllib.request.urlopen('http://127.0.0.1:$port/metrics').read().decode())" \
    >"$DIR/metrics-$port.txt"
  promtool check metrics <"$DIR/metrics-$port.txt" >"$DIR/promtool-$port.txt" 2>&1 \
    || fail "promtool check metrics on :$port: $(cat "$DIR/promtool-$port.txt")"
done

# query EXPR: the first sample's value, or "" when there is none yet.
query() {
  /usr/bin/python3 - "$P_PROM" "$1" <<'PY'
import json, sys, urllib.parse, urllib.request
port, expr = sys.argv[1], sys.argv[2]
url = "http://127.0.0.1:%s/api/v1/query?query=%s" % (port, urllib.parse.quote(expr))
try:
    result = json.load(urllib.request.urlopen(url))["data"]["result"]
except Exception:
    result = []
print(result[0]["value"][1] if result else "")
PY
}
# wait_for EXPR WANT: until Prometheus's answer is WANT (30 s at most).
wait_for() {
  local got=""
  for _ in $(seq 1 60); do
    got=$(query "$1")
    [ "$got" = "$2" ] && return 0
    sleep 0.5
  done
  fail "$1 = '$got', want $2 ($(tail -3 "$DIR/prometheus.log"))"
}
wait_for 'count(up{job="robotteam"} == 1)' 4
wait_for 'sum(robotteam_rpc_requests_total{service="demostore",method="/robotteam.v1.DemonstrationStore/GetStatistics",code="OK"})' 2
wait_for 'sum(robotteam_rpc_requests_total{service="demostore",method="/robotteam.v1.DemonstrationStore/BatchSubmitDemonstrations",code="OK"})' 1
wait_for 'count(robotteam_rpc_requests_total{service="gateway",method="/robotteam.v1.RobotGateway/GetStatus",code="OK"})' 1
wait_for 'count(robotteam_store_database_bytes > 0)' 1
wait_for 'robotteam_trainer_jobs{state="SUCCEEDED"}' 1
wait_for 'count(robotteam_trainer_samples_per_second > 0)' 1
wait_for 'robotteam_gateway_builds{state="SUCCEEDED"}' 1
wait_for 'robotteam_gateway_builds{state="FAILED"}' 0
wait_for 'sum(robotteam_gateway_robots)' 3
wait_for 'robotteam_gateway_robots{state="FAULT"}' 0
wait_for 'robotteam_predictor_model_version' 1
echo "1 passed, 0 failed"
