#!/bin/bash
# rtctl export from a demostore on SQLite, import into a demostore on PostgreSQL, and back: the
# demonstrations round-trip between the backends. Usage:
#   rtctl_store_backends_test.sh DEMOSTORE RTCTL CLUSTER_SCRIPT
# The PostgreSQL server is CTest's fixture cluster ($ROBOTTEAM_TEST_POSTGRES_URI_FILE), or one
# started here; without a server installed the test is skipped (exit 77), saying why.
set -euo pipefail
DEMOSTORE=$1
RTCTL=$2
CLUSTER=$3
source "$(dirname "$0")/../../scripts/lib/services.sh"
DIR=$(mktemp -d)
RT_LOG_DIR=$DIR
OWN_CLUSTER=
cleanup() {
  rt_stop_all
  if [ -n "$OWN_CLUSTER" ]; then sh "$CLUSTER" stop "$DIR/uri" || true; fi
  rm -rf "$DIR"
}
trap cleanup EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }

if [ -n "${ROBOTTEAM_TEST_POSTGRES_URI_FILE:-}" ]; then
  base=$(cat "$ROBOTTEAM_TEST_POSTGRES_URI_FILE")
else
  set +e
  base=$(sh "$CLUSTER" start "$DIR/uri" 2>"$DIR/cluster.log")
  code=$?
  set -e
  [ "$code" = 77 ] && { echo "SKIP: PostgreSQL: $(sed 's/^postgres_cluster: //' "$DIR/cluster.log")"; exit 77; }
  [ "$code" = 0 ] || fail "cluster did not start: $(cat "$DIR/cluster.log")"
  OWN_CLUSTER=1
fi
case "$base" in skip:*) echo "SKIP: PostgreSQL: ${base#skip: }"; exit 77 ;; esac
db="rt_roundtrip_$$"
psql -q "$base" -c "CREATE DATABASE $db" >/dev/null
pg_uri=${base/@\/postgres\?/@\/$db?}

# start NAME DB: a demostore on a free port; sets RT_ADDR.
start() {
  rt_start "$1" "serving on" "$DEMOSTORE" --db "$2" --listen 127.0.0.1:0 ||
    fail "demostore $1 did not start"
}
start sqlite "$DIR/store.db"
SQLITE=$RT_ADDR
start postgres "$pg_uri"
POSTGRES=$RT_ADDR
grep -q "database postgresql://postgres@/$db" "$DIR/postgres.log" || fail "log: $(cat "$DIR/postgres.log")"

"$RTCTL" synth --out "$DIR/in.jsonl" --structures 100 --per-structure 2 --seed 4 2>/dev/null
"$RTCTL" --store "$SQLITE" import "$DIR/in.jsonl" >/dev/null
"$RTCTL" --store "$SQLITE" export --out "$DIR/from-sqlite.jsonl" 2>/dev/null
out=$("$RTCTL" --store "$POSTGRES" import "$DIR/from-sqlite.jsonl")
[ "$out" = "stored 200 demonstrations from $DIR/from-sqlite.jsonl (0 already there)" ] \
  || fail "import into PostgreSQL said: $out"
"$RTCTL" --store "$POSTGRES" export --out "$DIR/from-postgres.jsonl" 2>/dev/null
diff <(sort "$DIR/in.jsonl") <(sort "$DIR/from-postgres.jsonl") >/dev/null \
  || fail "PostgreSQL's export differs from the SQLite store's"
# The same statistics (the figures whose JSON does not depend on a map's order).
figures() {
  "$RTCTL" --store "$1" --json stats |
    grep -o '"\(demonstrations\|structures\|demonstrators\|state_action_pairs\|mean_pairwise_order_agreement\|mean_modal_order_share\)":[^,}]*' |
    sort -u
}
[ "$(figures "$SQLITE")" = "$(figures "$POSTGRES")" ] \
  || fail "statistics differ: $(figures "$SQLITE" | tr '\n' ' ') vs $(figures "$POSTGRES" | tr '\n' ' ')"
psql -q "$base" -c "DROP DATABASE $db WITH (FORCE)" >/dev/null 2>&1 || true
echo "1 passed, 0 failed"
