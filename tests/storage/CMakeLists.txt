# Storage tests: real SQLite files, each test in a fresh temporary folder (store_fixture.h).
add_executable(storage_tests
  store_demonstrations_test.cc
  store_models_test.cc
  store_open_test.cc
  store_sqlite_test.cc
  store_statistics_test.cc
  store_structures_test.cc
)
target_link_libraries(storage_tests PRIVATE rt_storage GTest::gmock GTest::gtest_main Threads::Threads)
robotteam_warnings(storage_tests)
gtest_discover_tests(storage_tests DISCOVERY_TIMEOUT 30)
