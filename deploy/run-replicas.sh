#!/bin/bash
# Runs robotteam with replicas on this machine, without Docker, in the foreground: a PostgreSQL
# cluster of its own, two demostores on it, a trainer, two predictors and a gateway, with Debian's
# nginx in front of the demostores and the predictors as a gRPC balancer. The balancer listens on
# the store's and the predictor's usual ports, so clients (rtctl, tablets, the gateway) are
# pointed at it as at a single service; the replicas listen on other ports. Ctrl-C or SIGTERM
# stops everything. Build first (scripts/build.sh); apt-get install nginx postgresql.
#
#   deploy/run-replicas.sh [DATA_DIR]      # default: ./robotteam-replicas
#
# DATA_DIR holds postgres/ (the cluster: created on the first run, kept, reachable only through
# its Unix socket in that folder), nginx/ (the generated nginx.conf, its error and access logs),
# trainer/, gateway/ and logs/ (one log a process). A replica that exits is reported and the
# others go on serving (the balancer sends its calls to them); this script does not restart it,
# but prints the command that does.
# Any other process exiting stops everything. Environment:
#   ROBOTTEAM_DEMOSTORE_LISTEN   the store's balancer address (default 127.0.0.1:50051)
#   ROBOTTEAM_PREDICTOR_LISTEN   the predictor's balancer address (default 127.0.0.1:50053)
#   ROBOTTEAM_TRAINER_LISTEN     the trainer (default 127.0.0.1:50052; one trainer: it runs jobs)
#   ROBOTTEAM_GATEWAY_LISTEN     the gateway (default 127.0.0.1:50054; one gateway: it owns robots)
#   ROBOTTEAM_REPLICAS_STORE     the demostore replicas' addresses, space-separated
#                                (default "127.0.0.1:50151 127.0.0.1:50251"); one process each
#   ROBOTTEAM_REPLICAS_PREDICTOR the predictor replicas' addresses
#                                (default "127.0.0.1:50153 127.0.0.1:50253")
#   ROBOTTEAM_REPLICAS_DB        a libpq URI of an existing PostgreSQL database to use instead
#                                of the cluster in DATA_DIR/postgres
#   ROBOTTEAM_BUILD_DIR, ROBOTTEAM_TOKEN_FILE, ROBOTTEAM_SERVICE_TOKEN, ROBOTTEAM_START_TIMEOUT
#                                as for deploy/run-local.sh
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
DATA=${1:-robotteam-replicas}
mkdir -p "$DATA/logs" "$DATA/trainer" "$DATA/gateway" "$DATA/nginx/tmp"
DATA=$(cd "$DATA" && pwd)
BUILD=${ROBOTTEAM_BUILD_DIR:-build}
TIMEOUT=${ROBOTTEAM_START_TIMEOUT:-30}
RTCTL=$BUILD/clients/rtctl/rtctl
STORE=${ROBOTTEAM_DEMOSTORE_LISTEN:-127.0.0.1:50051}
TRAINER=${ROBOTTEAM_TRAINER_LISTEN:-127.0.0.1:50052}
PREDICTOR=${ROBOTTEAM_PREDICTOR_LISTEN:-127.0.0.1:50053}
GATEWAY=${ROBOTTEAM_GATEWAY_LISTEN:-127.0.0.1:50054}
read -r -a STORE_REPLICAS <<<"${ROBOTTEAM_REPLICAS_STORE:-127.0.0.1:50151 127.0.0.1:50251}"
read -r -a PREDICTOR_REPLICAS <<<"${ROBOTTEAM_REPLICAS_PREDICTOR:-127.0.0.1:50153 127.0.0.1:50253}"
say() { echo "run-replicas: $*"; }
die() { echo "run-replicas: $*" >&2; exit 1; }

for name in demostore trainer predictor; do
  [ -x "$BUILD/services/$name/$name" ] || die "$BUILD/services/$name/$name is not built (scripts/build.sh)"
done
[ -x "$RTCTL" ] || die "$RTCTL is not built (scripts/build.sh): it checks each process's health"
command -v nginx >/dev/null || [ -x /usr/sbin/nginx ] || die "nginx is not installed (apt-get install nginx)"
NGINX=$(command -v nginx || echo /usr/sbin/nginx)
[ ${#STORE_REPLICAS[@]} -ge 1 ] && [ ${#PREDICTOR_REPLICAS[@]} -ge 1 ] \
  || die "ROBOTTEAM_REPLICAS_STORE and ROBOTTEAM_REPLICAS_PREDICTOR need at least one address each"

if [ -n "${ROBOTTEAM_TOKEN_FILE:-}" ]; then
  [ -r "$ROBOTTEAM_TOKEN_FILE" ] || die "cannot read $ROBOTTEAM_TOKEN_FILE"
  export ROBOTTEAM_DEMOSTORE_TOKEN_FILE=$ROBOTTEAM_TOKEN_FILE ROBOTTEAM_TRAINER_TOKEN_FILE=$ROBOTTEAM_TOKEN_FILE \
    ROBOTTEAM_PREDICTOR_TOKEN_FILE=$ROBOTTEAM_TOKEN_FILE ROBOTTEAM_GATEWAY_TOKEN_FILE=$ROBOTTEAM_TOKEN_FILE
fi
if [ -n "${ROBOTTEAM_SERVICE_TOKEN:-}" ]; then
  export ROBOTTEAM_TRAINER_STORE_TOKEN=$ROBOTTEAM_SERVICE_TOKEN \
    ROBOTTEAM_PREDICTOR_STORE_TOKEN=$ROBOTTEAM_SERVICE_TOKEN \
    ROBOTTEAM_GATEWAY_STORE_TOKEN=$ROBOTTEAM_SERVICE_TOKEN \
    ROBOTTEAM_GATEWAY_PREDICTOR_TOKEN=$ROBOTTEAM_SERVICE_TOKEN
fi

# shellcheck source=scripts/lib/services.sh
source "$ROOT/scripts/lib/services.sh"
RT_LOG_DIR=$DATA/logs
# shellcheck disable=SC2034  # read by rt_start
RT_START_SECONDS=$TIMEOUT

# --- PostgreSQL: the cluster in DATA/postgres (socket only), unless ROBOTTEAM_REPLICAS_DB names one.
PG_DIR=$DATA/postgres
PG_BIN=""
PG_OURS=0
as_pg_owner() {
  # initdb and the server refuse to run as root: as root, the cluster belongs to the postgres user.
  if [ "$(id -u)" -eq 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi
}
pg_start() {
  for d in /usr/lib/postgresql/15/bin /usr/lib/postgresql/*/bin; do
    if [ -x "$d/initdb" ]; then PG_BIN=$d; break; fi
  done
  [ -n "$PG_BIN" ] || die "no PostgreSQL server installed (apt-get install postgresql), and ROBOTTEAM_REPLICAS_DB is not set"
  # The socket's path must fit a Unix socket name (107 bytes).
  [ ${#PG_DIR} -le 90 ] || die "$PG_DIR is too long a path for PostgreSQL's socket; use a shorter DATA_DIR"
  mkdir -p "$PG_DIR"
  if [ "$(id -u)" -eq 0 ]; then
    chown postgres "$PG_DIR"
    runuser -u postgres -- test -w "$PG_DIR" \
      || die "as root, the cluster belongs to the postgres user, which cannot reach $PG_DIR (let it through every parent folder, or use a DATA_DIR under /tmp)"
  fi
  if [ ! -f "$PG_DIR/data/PG_VERSION" ]; then
    say "creating a PostgreSQL cluster in $PG_DIR/data"
    as_pg_owner "$PG_BIN/initdb" -D "$PG_DIR/data" -U postgres --auth=trust -E UTF8 \
      --locale=C.UTF-8 >"$DATA/logs/initdb.log" 2>&1 || { cat "$DATA/logs/initdb.log" >&2; die "initdb failed"; }
  fi
  # No TCP port: the socket in PG_DIR only (port 5432 only names the socket file).
  as_pg_owner "$PG_BIN/pg_ctl" -D "$PG_DIR/data" -l "$PG_DIR/server.log" -w -t "$TIMEOUT" \
    -o "-c listen_addresses='' -k $PG_DIR -p 5432" start >/dev/null \
    || { tail -n 20 "$PG_DIR/server.log" >&2; die "PostgreSQL did not start"; }
  PG_OURS=1
  local base="postgresql://postgres@/postgres?host=$PG_DIR&port=5432"
  if [ -z "$(psql -qtA "$base" -c "SELECT 1 FROM pg_database WHERE datname = 'robotteam'")" ]; then
    psql -q "$base" -c "CREATE DATABASE robotteam" >/dev/null
  fi
  DB="postgresql://postgres@/robotteam?host=$PG_DIR&port=5432"
  say "postgres   serving on $PG_DIR/.s.PGSQL.5432  log $PG_DIR/server.log"
}
pg_stop() {
  [ "$PG_OURS" = 1 ] || return 0
  as_pg_owner "$PG_BIN/pg_ctl" -D "$PG_DIR/data" -m fast -w stop >/dev/null 2>&1 || true
  PG_OURS=0
  say "stopped postgres"
}

STOPPING=0
stop() {
  [ $STOPPING = 1 ] && return
  STOPPING=1
  rt_stop_all
  say "stopped every replica, the trainer, the gateway and nginx"
  pg_stop
}
trap stop EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# --- The balancer's configuration: one nginx server a service, its replicas as the upstream.
upstream_servers() {
  local a
  # max_fails/fail_timeout: a replica that refused a connection is left alone for 5 s, then tried
  # again with one call.
  for a in "$@"; do printf '    server %s max_fails=1 fail_timeout=5s;\n' "$a"; done
}
grpc_location() {
  cat <<CONF
    location / {
      grpc_pass grpc://$1;
      # A call that could not reach a replica (refused, reset before any answer, connect timeout)
      # goes to the next one. A call a replica had already received is not re-sent (nginx cannot
      # know whether it was applied): the client retries it, and the store's client_request_id
      # makes a retried submit harmless.
      grpc_next_upstream error timeout;
      grpc_next_upstream_tries 0;
      grpc_connect_timeout 2s;
      # Long-lived streams (the predictors' model watch, training progress, robot events) stay
      # silent for minutes; the services renew them every 10 minutes at most.
      grpc_read_timeout 1h;
      grpc_send_timeout 1h;
      client_body_timeout 1h;
    }
CONF
}
NG=$DATA/nginx
cat >"$NG/nginx.conf" <<CONF
# Generated by deploy/run-replicas.sh at every start; edits are lost. Run as
#   nginx -p $NG -c $NG/nginx.conf -e $NG/error.log
daemon off;
pid $NG/nginx.pid;
worker_processes 1;
error_log $NG/error.log notice;
events { worker_connections 1024; }
http {
  log_format grpc '\$time_iso8601 \$remote_addr "\$request" http=\$status '
                  'grpc=\$upstream_trailer_grpc_status\$upstream_http_grpc_status '
                  'upstream=\$upstream_addr \$request_time s';
  access_log $NG/access.log grpc;
  # Temporary files in DATA_DIR, not under /var/lib/nginx (which needs root).
  client_body_temp_path $NG/tmp/body;
  proxy_temp_path $NG/tmp/proxy;
  fastcgi_temp_path $NG/tmp/fastcgi;
  uwsgi_temp_path $NG/tmp/uwsgi;
  scgi_temp_path $NG/tmp/scgi;
  # The services enforce their own message size limit (8 MiB) with a gRPC status.
  client_max_body_size 0;

  upstream robotteam_store {
$(upstream_servers "${STORE_REPLICAS[@]}")
    keepalive 32;
  }
  upstream robotteam_predictor {
$(upstream_servers "${PREDICTOR_REPLICAS[@]}")
    keepalive 32;
  }
  server {
    listen $STORE http2;
$(grpc_location robotteam_store)
  }
  server {
    listen $PREDICTOR http2;
$(grpc_location robotteam_predictor)
  }
}
CONF
"$NGINX" -t -q -p "$NG" -c "$NG/nginx.conf" -e "$NG/error.log" \
  || die "nginx refused $NG/nginx.conf (above)"

# health FLAG ADDRESS: 0 when the address answers SERVING; for a predictor, which is NOT_SERVING
# until a model has been promoted, an answer (rtctl's exit 1) is enough.
health() {
  local code=0
  "$RTCTL" "--$1" "$2" health "$1" >/dev/null 2>&1 || code=$?
  [ "$code" = 0 ] || { [ "$1" = predictor ] && [ "$code" = 1 ]; }
}
wait_healthy() {
  local label=$1 flag=$2 address=$3 pid=$4 deadline=$((SECONDS + TIMEOUT))
  until health "$flag" "$address"; do
    kill -0 "$pid" 2>/dev/null || { tail -n 20 "$DATA/logs/$label.log" >&2; die "$label exited at start"; }
    [ $SECONDS -lt $deadline ] || { tail -n 20 "$DATA/logs/$label.log" >&2; die "$label is not SERVING after $TIMEOUT s"; }
    sleep 0.1
  done
}
# start LABEL FLAG ADDRESS BINARY ARGS...: starts it listening on ADDRESS and waits until it serves.
REPLICA_LABELS=()
declare -A COMMANDS=()
start() {
  local label=$1 flag=$2 address=$3 binary=$BUILD/services/$4/$4
  shift 4
  # Quoted for a shell: the PostgreSQL URI has an & in it.
  COMMANDS[$label]=$(printf '%q ' "$binary" --listen "$address" "$@")
  rt_start "$label" "serving on" "$binary" --listen "$address" "$@" || die "$label did not start"
  wait_healthy "$label" "$flag" "$address" "$RT_PID"
  printf 'run-replicas: %-12s serving on %-16s pid %-7s log %s\n' "$label" "$address" "$RT_PID" "$RT_LOG_DIR/$label.log"
}

if [ -n "${ROBOTTEAM_REPLICAS_DB:-}" ]; then
  DB=$ROBOTTEAM_REPLICAS_DB
else
  pg_start
fi
i=0
for address in "${STORE_REPLICAS[@]}"; do
  i=$((i + 1))
  start "demostore-$i" store "$address" demostore --db "$DB"
  REPLICA_LABELS+=("demostore-$i")
done

# The balancer, before anything that calls the store through it.
# daemon off: the master stays this script's child, stopped with the rest.
"$NGINX" -p "$NG" -c "$NG/nginx.conf" -e "$NG/error.log" 2>>"$DATA/logs/nginx.log" &
NGINX_PID=$!
rt_track nginx "$NGINX_PID"
wait_healthy nginx store "$STORE" "$NGINX_PID"
printf 'run-replicas: %-12s serving on %-16s pid %-7s log %s\n' "balancer" "$STORE $PREDICTOR" "$NGINX_PID" "$NG/error.log"

start trainer trainer "$TRAINER" trainer --store "$STORE" --data-dir "$DATA/trainer"
i=0
for address in "${PREDICTOR_REPLICAS[@]}"; do
  i=$((i + 1))
  start "predictor-$i" predictor "$address" predictor --store "$STORE"
  REPLICA_LABELS+=("predictor-$i")
done
if [ -x "$BUILD/services/gateway/gateway" ]; then
  start gateway gateway "$GATEWAY" gateway --store "$STORE" --predictor "$PREDICTOR" \
    --data-dir "$DATA/gateway"
else
  say "skipping gateway: $BUILD/services/gateway/gateway is not built"
fi

say "${#RT_PIDS[@]} processes running (${RT_NAMES[*]}); clients use the store at $STORE, the predictor at $PREDICTOR; Ctrl-C stops them"

# Until a signal arrives or a process exits on its own: a replica with others of its kind still
# running is reported and the rest go on; anything else stops everything.
is_replica() { [[ " ${REPLICA_LABELS[*]} " == *" $1 "* ]]; }
declare -A GONE=()
while true; do
  alive=()
  for i in "${!RT_PIDS[@]}"; do [ -z "${GONE[$i]:-}" ] && alive+=("${RT_PIDS[$i]}"); done
  set +e
  wait -n "${alive[@]}"
  code=$?
  set -e
  for i in "${!RT_PIDS[@]}"; do
    [ -n "${GONE[$i]:-}" ] && continue
    kill -0 "${RT_PIDS[$i]}" 2>/dev/null && continue
    GONE[$i]=1
    name=${RT_NAMES[$i]}
    kind=${name%-*}
    left=0
    for j in "${!RT_PIDS[@]}"; do
      [ -z "${GONE[$j]:-}" ] && [ "${RT_NAMES[$j]%-*}" = "$kind" ] && is_replica "${RT_NAMES[$j]}" && left=$((left + 1))
    done
    if is_replica "$name" && [ $left -gt 0 ]; then
      say "$name exited (status $code); the balancer sends its calls to the other $kind replicas ($left left)"
      say "(this script does not restart it; by hand, from $ROOT: ${COMMANDS[$name]}2>>$RT_LOG_DIR/$name.log)"
    else
      echo "run-replicas: $name exited (status $code); stopping the others. The end of $RT_LOG_DIR/$name.log:" >&2
      tail -n 20 "$RT_LOG_DIR/$name.log" >&2 || true
      exit 1
    fi
  done
done
