#!/bin/sh
# The whole test suite: installs what is missing, builds, runs every test through CTest, then
# builds the unit tests (core/, storage/) under AddressSanitizer and UndefinedBehaviorSanitizer
# in build-asan/ and runs them too.
set -eu
cd "$(dirname "$0")/.."
./scripts/build.sh
echo "== tests"
(cd build && ctest --output-on-failure -j2 --timeout 600)

echo "== unit tests under AddressSanitizer + UndefinedBehaviorSanitizer"
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DROBOTTEAM_UNIT_ONLY=ON \
  -DROBOTTEAM_SANITIZE=ON >/dev/null
cmake --build build-asan -j2
(cd build-asan && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
  ctest --output-on-failure -j2 --timeout 600)
