#!/bin/sh
# The sanitizer runs that do not fit CI's 30 minutes (docs/reliability.md, "Sanitizers"):
#   asan: the whole tree (services, clients and their tests included) built with
#         AddressSanitizer + UndefinedBehaviorSanitizer in build-asan-full/, every CTest test
#         (with clang when it is installed, as CI's sanitizer stage: it compiles the Eigen-heavy
#         code under ASan far faster than gcc);
#   tsan: built with ThreadSanitizer in build-tsan/: the services' tests (the multi-threaded
#         part: gRPC handlers, job queues, the pacing and camera threads), the storage tests
#         (concurrent readers and writers on SQLite) and core's multi-threaded training tests.
# TSan builds with gcc, as the main build.
# Usage: scripts/sanitize-all.sh [asan|tsan|all] (default all); extra CTest arguments through
# CTEST_ARGS (e.g. CTEST_ARGS='-R Trainer'), gtest ones for the TSan binaries through GTEST_ARGS.
# Exit status: non-zero if any run had a failure. Takes about an hour on 2 cores.
set -eu
cd "$(dirname "$0")/.."
mode=${1:-all}
status=0

if [ "$mode" = asan ] || [ "$mode" = all ]; then
  echo "== the whole tree under AddressSanitizer + UndefinedBehaviorSanitizer (build-asan-full)"
  compiler=g++
  if command -v clang++ >/dev/null 2>&1; then compiler=clang++; fi
  # CMake cannot switch the compiler of an existing build directory.
  if [ -f build-asan-full/CMakeCache.txt ] &&
     ! grep -q "^CMAKE_CXX_COMPILER:.*/$compiler\$" build-asan-full/CMakeCache.txt; then
    rm -rf build-asan-full
  fi
  cmake -S . -B build-asan-full -DCMAKE_BUILD_TYPE=RelWithDebInfo -DROBOTTEAM_SANITIZE=ON \
    -DCMAKE_CXX_COMPILER=$compiler >/dev/null
  cmake --build build-asan-full -j2
  # shellcheck disable=SC2086
  lsan_supp="$(pwd)/tests/lsan.supp"
  (cd build-asan-full && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
    LSAN_OPTIONS="suppressions=$lsan_supp" \
    ctest --output-on-failure -j2 --timeout 1200 ${CTEST_ARGS:-}) || status=1
fi

if [ "$mode" = tsan ] || [ "$mode" = all ]; then
  echo "== the services' tests under ThreadSanitizer (build-tsan)"
  cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DROBOTTEAM_TSAN=ON >/dev/null
  cmake --build build-tsan -j2 --target trainer_tests predictor_tests gateway_tests \
    demostore_tests auth_matrix_tests storage_tests nn_tests
  # Only third-party reports are suppressed (tests/tsan.supp says why). Each binary runs whole
  # (gtest), one after the other, its output in build-tsan/NAME.log; a failed test fails the run,
  # and so does a TSan report outside the two classes that follow from gRPC not being
  # instrumented (scripts/tsan_triage.py says which they are).
  tsan() {
    echo "-- $*"
    log="build-tsan/$(basename "$1").log"
    rc=0
    # shellcheck disable=SC2086
    TSAN_OPTIONS="exitcode=66 second_deadlock_stack=1 suppressions=$(pwd)/tests/tsan.supp" \
      "$@" ${GTEST_ARGS:-} >"$log" 2>&1 || rc=$?
    grep -E '^\[  (PASSED|FAILED) ' "$log" || true
    if [ "$rc" -ne 0 ] && [ "$rc" -ne 66 ]; then status=1; fi
    python3 scripts/tsan_triage.py "$log" || status=1
  }
  for t in trainer_tests predictor_tests gateway_tests demostore_tests auth_matrix_tests; do
    tsan "build-tsan/tests/services/$t"
  done
  tsan build-tsan/tests/storage/storage_tests
  tsan build-tsan/tests/core/nn/nn_tests --gtest_filter='NnModelTest.*:NnOptimizerTest.*'
fi
exit $status
