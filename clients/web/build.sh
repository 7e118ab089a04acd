#!/bin/bash
# Builds the console into clients/web/dist: installs the npm packages from the committed
# package-lock.json (npm ci, skipped while node_modules matches it), generates the TypeScript for
# proto/ with protoc-gen-es (from that install; the generated code is not committed, so it can
# never drift from the protos), type-checks everything with tsc, and bundles the page and the
# server with esbuild. CMake never runs this; scripts/run.sh and the browser tests do.
#
#   bash clients/web/build.sh            then   node clients/web/dist/server.mjs --help
#   bash clients/web/build.sh --install-only   (only the npm packages)
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
cd "$HERE"
# One build at a time (the two browser tests and a person may start one together).
exec 9>"$HERE/.build.lock"
flock 9
fail() { echo "console build: $*" >&2; exit 1; }

command -v node >/dev/null || fail "node is not installed (Node.js >= 18; scripts/install-console-deps.sh)"
command -v npm >/dev/null || fail "npm is not installed (scripts/install-console-deps.sh)"
command -v protoc >/dev/null || fail "protoc is not installed (scripts/install-deps.sh)"
major=$(node -p 'process.versions.node.split(".")[0]')
[ "$major" -ge 18 ] || fail "Node.js $(node --version) is too old: the console needs >= 18"

STAMP=node_modules/.robotteam-package-lock.json
if ! cmp -s package-lock.json "$STAMP"; then
  echo "== console: npm ci"
  # --ignore-scripts: no package needs its install script (esbuild's binary comes as an
  # optional dependency package; puppeteer-core downloads nothing).
  npm ci --ignore-scripts --no-audit --no-fund --prefer-offline --loglevel=error >/dev/null \
    || fail "npm ci failed (the npm registry or its cache must be reachable)"
  cp package-lock.json "$STAMP"
fi
if [ "${1:-}" = --install-only ]; then
  echo "console: npm packages installed in $HERE/node_modules"
  exit 0
fi

# Up to date: nothing that goes into dist/ is newer than its last build.
if [ -f dist/.built ] && [ -z "$(find src test "$ROOT/proto" package-lock.json tsconfig.json build.sh \
     -newer dist/.built -print -quit)" ]; then
  echo "console: up to date in $HERE/dist"
  exit 0
fi

echo "== console: protoc-gen-es"
rm -rf gen && mkdir -p gen
PROTOS=$(cd "$ROOT/proto" && find . -name '*.proto' | sed 's|^\./||' | sort)
# shellcheck disable=SC2086
protoc -I "$ROOT/proto" -I /usr/include \
  --plugin=protoc-gen-es=node_modules/.bin/protoc-gen-es \
  --es_out=gen --es_opt=target=ts,import_extension=none $PROTOS

echo "== console: tsc (type check)"
node_modules/.bin/tsc -p tsconfig.json

echo "== console: esbuild"
mkdir -p dist
node_modules/.bin/esbuild src/page/main.ts --bundle --minify --sourcemap --target=chrome100,safari15,firefox100 \
  --outfile=dist/app.js --log-level=warning
node_modules/.bin/esbuild src/server/main.ts --bundle --platform=node --format=esm --target=node18 \
  --outfile=dist/server.mjs --log-level=warning \
  --banner:js="import { createRequire as __cr } from 'node:module'; const require = __cr(import.meta.url);"
node_modules/.bin/esbuild test/browser_test.ts --bundle --platform=node --format=esm --target=node18 \
  --outfile=dist/browser_test.mjs --log-level=warning --packages=external
cp src/page/index.html src/page/app.css dist/
touch dist/.built
echo "console built: node $HERE/dist/server.mjs (--help for its flags)"
