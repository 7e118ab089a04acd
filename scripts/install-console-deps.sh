#!/bin/sh
# Installs what the browser console and its browser tests need: Debian 12's chromium (the tests'
# headless browser), Debian's nodejs and npm when no node is installed, and the console's npm
# packages from clients/web/package-lock.json (npm ci into clients/web/node_modules, skipped while
# it matches the lock file). Idempotent: apt is not touched when nothing is missing.
# scripts/test.sh runs it, so CI runs the browser tests; the main job (scripts/run.sh with
# ROBOTTEAM_CONSOLE=1) runs it with --no-browser: it needs no chromium.
#
#   scripts/install-console-deps.sh [--no-browser]
set -eu
cd "$(dirname "$0")/.."

missing=""
if [ "${1:-}" != --no-browser ] &&
   ! dpkg-query -W -f='${Status}' chromium 2>/dev/null | grep -q "install ok installed"; then
  missing="chromium"
fi
# A node that is already there (Debian's 18 or a newer one) is used as it is.
if ! command -v node >/dev/null 2>&1; then missing="$missing nodejs"; fi
if ! command -v npm >/dev/null 2>&1; then missing="$missing npm"; fi

if [ -n "$missing" ]; then
  if [ "$(id -u)" -ne 0 ]; then
    echo "install-console-deps: missing packages:$missing; run as root to install them" >&2
    exit 1
  fi
  echo "install-console-deps: installing$missing"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  # shellcheck disable=SC2086
  apt-get install -y -qq --no-install-recommends $missing >/dev/null
else
  echo "install-console-deps: nothing to install from Debian"
fi

bash clients/web/build.sh --install-only
