#!/bin/sh
# Installs what scripts/bench-vs-pytorch.sh compares against: Debian's PyTorch (python3-torch,
# for /usr/bin/python3) and OpenBLAS. Without OpenBLAS, Debian's PyTorch runs its dense layers
# on the reference BLAS, about ten times slower, which would flatter robotteam. The build and
# the tests never need these. Idempotent.
set -eu
PACKAGES="python3-torch libopenblas0-pthread"
missing=""
for p in $PACKAGES; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing="$missing $p"
  fi
done
if [ -z "$missing" ]; then
  echo "install-bench-deps: all packages present"
  exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
  echo "install-bench-deps: missing packages:$missing; run as root to install them" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
# shellcheck disable=SC2086
apt-get install -y -qq --no-install-recommends $missing
