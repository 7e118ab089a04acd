#!/bin/bash
# Checks of deploy/ (a CTest test, tests/deploy/CMakeLists.txt):
#   1. docker-compose accepts deploy/docker-compose.yml (no engine needed) and it declares the
#      four services and the three volumes; it accepts deploy/docker-compose.replicas.yml too
#      (PostgreSQL, two demostores, two predictors, the balancer publishing 50051 and 50053), and
#      nginx accepts its balancer's deploy/nginx-replicas.conf (names mapped to loopback);
#   2. deploy/run-local.sh starts every built service on free loopback ports, each SERVING in
#      health (the predictor answering: it is NOT_SERVING until a model is promoted), and SIGTERM
#      to the script stops them all.
#
#   run_test.sh SOURCE_DIR BUILD_DIR
set -euo pipefail
SRC=$1
BUILD=$2
fail() { echo "FAIL: $*" >&2; exit 1; }
checks=0

echo "== docker-compose config"
command -v docker-compose >/dev/null \
  || fail "docker-compose is not installed (Debian package docker-compose; scripts/install-deps.sh)"
docker-compose -f "$SRC/deploy/docker-compose.yml" config -q || fail "docker-compose refused the file"
services=$(docker-compose -f "$SRC/deploy/docker-compose.yml" config --services | sort | tr '\n' ' ')
[ "$services" = "demostore gateway predictor trainer " ] || fail "services are: $services"
volumes=$(docker-compose -f "$SRC/deploy/docker-compose.yml" config --volumes | sort | tr '\n' ' ')
[ "$volumes" = "demostore-db gateway-data trainer-data " ] || fail "volumes are: $volumes"
echo "ok: services $services; volumes $volumes"
checks=$((checks + 1))

echo "== docker-compose config of the replicas"
REPLICAS=$SRC/deploy/docker-compose.replicas.yml
docker-compose -f "$REPLICAS" config -q || fail "docker-compose refused the replicas file"
services=$(docker-compose -f "$REPLICAS" config --services | sort | tr '\n' ' ')
[ "$services" = "balancer demostore-1 demostore-2 gateway postgres predictor-1 predictor-2 trainer " ] \
  || fail "replica services are: $services"
resolved=$(docker-compose -f "$REPLICAS" config)
# Clients reach the balancer on the usual ports; the replicas publish none; nothing calls a
# replica by name but the balancer.
balancer_ports=$(sed -n '/^  balancer:/,/^  [a-z]/p' <<<"$resolved" | grep -oE ':5005[0-9]:5005[0-9]' | tr '\n' ' ')
[ "$balancer_ports" = ":50051:50051 :50053:50053 " ] || fail "the balancer publishes: $balancer_ports"
for replica in demostore-1 demostore-2 predictor-1 predictor-2; do
  sed -n "/^  $replica:/,/^  [a-z]/p" <<<"$resolved" | grep -q '^    ports:' && fail "$replica publishes a port"
done
grep -E -- '--(store|predictor)=(demostore|predictor)-' "$REPLICAS" && fail "a service calls a replica directly"
grep -q -- '--db=postgresql://robotteam@postgres:5432/robotteam' <<<"$resolved" || fail "the demostores are not on PostgreSQL"
echo "ok: services $services; the balancer publishes $balancer_ports"
NGINX=$(command -v nginx || echo /usr/sbin/nginx)
if [ -x "$NGINX" ]; then
  NG=$(mktemp -d)
  # The compose network's names and ports, mapped to loopback; temporary files in NG.
  sed -e 's/server \(demostore\|predictor\)-[0-9]*:/server 127.0.0.1:/' \
    -e 's|listen \([0-9]*\) http2|listen 127.0.0.1:\1 http2|' -e "s|/dev/stdout|$NG/access.log|" \
    -e "s|^http {|http {\n  client_body_temp_path $NG/body; proxy_temp_path $NG/proxy; fastcgi_temp_path $NG/f; uwsgi_temp_path $NG/u; scgi_temp_path $NG/s;|" \
    "$SRC/deploy/nginx-replicas.conf" >"$NG/nginx.conf"
  "$NGINX" -t -q -p "$NG" -c "$NG/nginx.conf" -e "$NG/error.log" -g "pid $NG/nginx.pid;" \
    || { rm -rf "$NG"; fail "nginx refused deploy/nginx-replicas.conf"; }
  rm -rf "$NG"
  echo "ok: nginx -t accepts deploy/nginx-replicas.conf"
else
  echo "note: nginx is not installed: deploy/nginx-replicas.conf not checked (apt-get install nginx)"
fi
checks=$((checks + 1))

echo "== deploy/run-local.sh"
TMP=$(mktemp -d)
PID=
cleanup() {
  if [ -n "$PID" ] && kill -0 "$PID" 2>/dev/null; then kill -TERM "$PID"; wait "$PID" || true; fi
  rm -rf "$TMP"
}
trap cleanup EXIT
read -r P1 P2 P3 P4 < <(/usr/bin/python3 -c '
import socket
socks = [socket.socket() for _ in range(4)]
for s in socks: s.bind(("127.0.0.1", 0))
print(*[s.getsockname()[1] for s in socks])')
export ROBOTTEAM_BUILD_DIR=$BUILD ROBOTTEAM_DEMOSTORE_LISTEN=127.0.0.1:$P1 \
  ROBOTTEAM_TRAINER_LISTEN=127.0.0.1:$P2 ROBOTTEAM_PREDICTOR_LISTEN=127.0.0.1:$P3 \
  ROBOTTEAM_GATEWAY_LISTEN=127.0.0.1:$P4
bash "$SRC/deploy/run-local.sh" "$TMP/data" >"$TMP/out" 2>&1 &
PID=$!
for _ in $(seq 1 600); do
  grep -q "services running" "$TMP/out" && break
  kill -0 "$PID" 2>/dev/null || fail "run-local.sh exited: $(cat "$TMP/out")"
  sleep 0.1
done
grep -q "services running" "$TMP/out" || fail "run-local.sh did not start within 60 s: $(cat "$TMP/out")"
cat "$TMP/out"
RTCTL=$BUILD/clients/rtctl/rtctl
started=$(sed -n 's/^run-local: \([a-z]*\) *serving on.*/\1/p' "$TMP/out" | tr '\n' ' ')
for name in $started; do
  case $name in
    demostore) "$RTCTL" --store "127.0.0.1:$P1" health store ;;
    trainer) "$RTCTL" --trainer "127.0.0.1:$P2" health trainer ;;
    # NOT_SERVING (exit 1) until a model has been promoted, and this store has none.
    predictor) code=0; "$RTCTL" --predictor "127.0.0.1:$P3" health predictor || code=$?; [ $code -le 1 ] ;;
    gateway) "$RTCTL" --gateway "127.0.0.1:$P4" health gateway ;;
  esac || fail "$name is not SERVING"
done
for name in demostore trainer predictor gateway; do
  if [ -x "$BUILD/services/$name/$name" ]; then
    [[ " $started " == *" $name "* ]] || fail "$name is built but run-local.sh did not start it"
  else
    grep -q "skipping $name" "$TMP/out" || fail "$name is not built and run-local.sh did not say so"
  fi
done
[ -f "$TMP/data/logs/demostore.log" ] && [ -f "$TMP/data/demostore.db" ] || fail "no log or database in the data dir"
checks=$((checks + 1))

kill -TERM "$PID"
code=0
for _ in $(seq 1 300); do kill -0 "$PID" 2>/dev/null || break; sleep 0.1; done
kill -0 "$PID" 2>/dev/null && fail "run-local.sh still runs 30 s after SIGTERM"
wait "$PID" || code=$?
PID=
[ "$code" = 143 ] || fail "run-local.sh exited with $code after SIGTERM, want 143: $(cat "$TMP/out")"
for name in $started; do
  grep -q "stopped $name" "$TMP/out" || fail "run-local.sh did not stop $name: $(cat "$TMP/out")"
  "$RTCTL" --store "127.0.0.1:$P1" --trainer "127.0.0.1:$P2" --predictor "127.0.0.1:$P3" \
    --gateway "127.0.0.1:$P4" health "$([ "$name" = demostore ] && echo store || echo "$name")" \
    >/dev/null 2>&1 && fail "$name still answers after run-local.sh stopped"
done
grep "stopped" "$TMP/out"
checks=$((checks + 1))
echo "$checks passed, 0 failed"
