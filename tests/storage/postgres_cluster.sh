#!/bin/sh
# A throwaway PostgreSQL cluster for the tests, in a new folder under /tmp: Unix socket only (no
# TCP port is taken), trust authentication for the local superuser, fsync off (a test never
# survives a power loss, and it makes a database per test cheap).
#
#   postgres_cluster.sh start URI_FILE    # writes the connection URI to URI_FILE (and prints it)
#   postgres_cluster.sh stop URI_FILE     # stops that server, removes its folder and URI_FILE
#   postgres_cluster.sh halt URI_FILE     # stops the server, keeping its data (an outage)
#   postgres_cluster.sh resume URI_FILE   # starts it again after halt
#   postgres_cluster.sh fixture URI_FILE  # as start, but when no server is installed writes
#                                         # "skip: REASON" to URI_FILE and exits 0 (CTest's
#                                         # fixture: the tests then skip with that reason)
#
# start exits 77 when no PostgreSQL server is installed (Debian's postgresql package), so a
# caller can skip with that reason. initdb refuses to run as root: as root, the cluster belongs to
# the postgres user (created by the package), and its folder is under /tmp so that user can reach
# it.
set -eu

cmd=${1:?usage: postgres_cluster.sh start|stop|halt|resume|fixture URI_FILE}
uri_file=${2:?usage: postgres_cluster.sh start|stop|halt|resume|fixture URI_FILE}
port=5432  # only names the socket file in the cluster's own folder

bindir=""
for d in /usr/lib/postgresql/15/bin /usr/lib/postgresql/*/bin; do
  if [ -x "$d/initdb" ] && [ -x "$d/pg_ctl" ]; then bindir=$d; break; fi
done

as_owner() {
  if [ "$(id -u)" -eq 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi
}

no_server="no PostgreSQL server installed (no /usr/lib/postgresql/*/bin/initdb; apt-get install postgresql)"

server_options() {
  echo "-c listen_addresses='' -k $1 -p $port -c fsync=off -c synchronous_commit=off -c full_page_writes=off -c max_connections=300"
}

cluster_dir() {
  dir=$(sed -n 's/.*host=\([^&]*\).*/\1/p' "$uri_file")
  case "$dir" in
    /tmp/robotteam-pg.*) ;;
    *) echo "postgres_cluster: $uri_file does not name a cluster of ours" >&2; exit 1 ;;
  esac
}

case "$cmd" in
  fixture)
    if [ -z "$bindir" ]; then
      echo "skip: $no_server" >"$uri_file"
      echo "postgres_cluster: $no_server; the PostgreSQL tests will skip"
      exit 0
    fi
    exec "$0" start "$uri_file"
    ;;
  start)
    if [ -z "$bindir" ]; then
      echo "postgres_cluster: $no_server" >&2
      exit 77
    fi
    dir=$(mktemp -d /tmp/robotteam-pg.XXXXXX)
    if [ "$(id -u)" -eq 0 ]; then chown postgres "$dir"; fi
    if ! as_owner "$bindir/initdb" -D "$dir/data" -U postgres --auth=trust -E UTF8 \
        --locale=C.UTF-8 >"$dir/initdb.log" 2>&1; then
      cat "$dir/initdb.log" >&2; rm -rf "$dir"; exit 1
    fi
    if ! as_owner "$bindir/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 30 \
        -o "$(server_options "$dir")" \
        start >/dev/null; then
      cat "$dir/server.log" >&2; rm -rf "$dir"; exit 1
    fi
    uri="postgresql://postgres@/postgres?host=$dir&port=$port"
    echo "$uri" >"$uri_file"
    echo "$uri"
    ;;
  halt)
    cluster_dir
    as_owner "$bindir/pg_ctl" -D "$dir/data" -m fast -w stop >/dev/null
    ;;
  resume)
    cluster_dir
    as_owner "$bindir/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 30 \
      -o "$(server_options "$dir")" start >/dev/null
    ;;
  stop)
    [ -f "$uri_file" ] || exit 0
    if grep -q '^skip:' "$uri_file"; then rm -f "$uri_file"; exit 0; fi
    cluster_dir
    if [ -n "$bindir" ] && [ -f "$dir/data/postmaster.pid" ]; then
      as_owner "$bindir/pg_ctl" -D "$dir/data" -m immediate -w stop >/dev/null 2>&1 || true
    fi
    rm -rf "$dir" "$uri_file"
    ;;
  *)
    echo "usage: postgres_cluster.sh start|stop|halt|resume|fixture URI_FILE" >&2
    exit 2
    ;;
esac
