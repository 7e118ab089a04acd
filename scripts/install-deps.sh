#!/bin/sh
# Installs the Debian 12 packages robotteam builds and tests with. Idempotent: a package already
# present is left alone, and apt is not touched at all when nothing is missing. clang and
# libclang-rt-14-dev (libFuzzer's runtime, libclang_rt.fuzzer) build the sanitizer and fuzz stage.
# libpq-dev is the store's PostgreSQL client; postgresql is the server the store tests start a
# throwaway cluster of (they skip without it); prometheus-cpp-dev makes every service's metrics,
# and prometheus is the real server a test scrapes them with (it skips without it). nginx is the
# gRPC balancer the replica test (tests/deploy/replicas_test.sh) and deploy/run-replicas.sh run
# unprivileged from a folder of their own; its system service is not used.
# libpng-dev and libjpeg-dev: image files are read and written on them directly, not through
# OpenCV's imgcodecs, whose ~120 shared libraries slowed every rtctl start.
set -eu

PACKAGES="build-essential cmake pkg-config \
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler \
  libeigen3-dev libopencv-dev libopencv-contrib-dev libpng-dev libjpeg-dev \
  libspdlog-dev libsqlite3-dev libgtest-dev libgmock-dev libbenchmark-dev \
  nlohmann-json3-dev libcli11-dev libssl-dev openssl sqlite3 libpq-dev postgresql \
  prometheus-cpp-dev prometheus nginx python3 \
  python3-grpcio python3-protobuf docker-compose xvfb xauth xdotool \
  clang libclang-rt-14-dev"

missing=""
for p in $PACKAGES; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing="$missing $p"
  fi
done

if [ -z "$missing" ]; then
  echo "install-deps: all packages present"
  exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
  echo "install-deps: missing packages:$missing; run as root to install them" >&2
  exit 1
fi

echo "install-deps: installing$missing"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
# shellcheck disable=SC2086
apt-get install -y -qq --no-install-recommends $missing
