#!/bin/sh
# The whole test suite: installs what is missing, builds, runs every test through CTest, then
# builds the unit tests (core/, storage/) and the fuzz targets (tests/fuzz/) under
# AddressSanitizer and UndefinedBehaviorSanitizer in build-asan/ and runs them too (each fuzz
# target for a fixed number of executions, the same on every machine: tests/fuzz/CMakeLists.txt).
# The whole tree under the sanitizers, and ThreadSanitizer, do not fit CI's time:
# scripts/sanitize-all.sh runs them.
set -eu
cd "$(dirname "$0")/.."
./scripts/build.sh
# The browser tests' chromium and the console's npm packages (they skip without them).
./scripts/install-console-deps.sh
echo "== tests"
(cd build && ctest --output-on-failure -j2 --timeout 600)

echo "== unit tests and fuzz targets under AddressSanitizer + UndefinedBehaviorSanitizer"
# With clang (scripts/install-deps.sh installs it) the same build also builds the libFuzzer
# targets of tests/fuzz/, and CTest runs each for a bounded time over its committed corpus and
# replays its regression inputs; with gcc alone only the unit tests run here.
if command -v clang++ >/dev/null 2>&1; then
  asan_compiler="-DCMAKE_CXX_COMPILER=clang++ -DROBOTTEAM_FUZZ=ON"
  fuzz=ON
else
  asan_compiler="-DROBOTTEAM_FUZZ=OFF"
  fuzz=OFF
fi
# CMake cannot switch the compiler of an existing build directory: a build-asan/ made with the
# other one (an older checkout's gcc build) starts afresh.
if [ -f build-asan/CMakeCache.txt ] && ! grep -q "^ROBOTTEAM_FUZZ:BOOL=$fuzz\$" build-asan/CMakeCache.txt; then
  rm -rf build-asan
fi
# shellcheck disable=SC2086
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DROBOTTEAM_UNIT_ONLY=ON \
  -DROBOTTEAM_SANITIZE=ON $asan_compiler >/dev/null
cmake --build build-asan -j2
(cd build-asan && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
  ctest --output-on-failure -j2 --timeout 600)
