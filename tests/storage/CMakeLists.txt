# Storage tests: each test on a fresh store, on SQLite (a file in a temporary folder) and on
# PostgreSQL (a new database in a throwaway cluster; store_fixture.h). CTest starts one cluster
# for the whole run (the fixture below; postgres_cluster.sh), which the demostore service tests
# share; the binary run by hand starts its own. Without a PostgreSQL server installed those tests
# skip, saying so.
find_package(PostgreSQL REQUIRED)  # imported targets are per folder
add_executable(storage_tests
  group_commit_queue_test.cc
  store_demonstrations_test.cc
  store_models_test.cc
  store_open_test.cc
  store_postgres_group_test.cc
  store_postgres_test.cc
  store_sqlite_test.cc
  store_statistics_test.cc
  store_structures_test.cc
)
target_link_libraries(storage_tests PRIVATE rt_storage PostgreSQL::PostgreSQL GTest::gmock
  GTest::gtest_main Threads::Threads)
target_compile_definitions(storage_tests PRIVATE
  ROBOTTEAM_POSTGRES_CLUSTER_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/postgres_cluster.sh")
robotteam_warnings(storage_tests)

# The run's PostgreSQL cluster (a CTest fixture: started before the first test that needs it,
# stopped after the last). Tests find it through ROBOTTEAM_TEST_POSTGRES_URI_FILE.
set(ROBOTTEAM_POSTGRES_URI_FILE ${CMAKE_BINARY_DIR}/tests/postgres-cluster.uri CACHE INTERNAL "")
set(ROBOTTEAM_POSTGRES_TEST_ENV "ROBOTTEAM_TEST_POSTGRES_URI_FILE=${ROBOTTEAM_POSTGRES_URI_FILE}"
  CACHE INTERNAL "")
add_test(NAME storage.PostgresClusterStart
  COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/postgres_cluster.sh fixture ${ROBOTTEAM_POSTGRES_URI_FILE})
set_tests_properties(storage.PostgresClusterStart PROPERTIES FIXTURES_SETUP robotteam_postgres
  TIMEOUT 60)
add_test(NAME storage.PostgresClusterStop
  COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/postgres_cluster.sh stop ${ROBOTTEAM_POSTGRES_URI_FILE})
set_tests_properties(storage.PostgresClusterStop PROPERTIES FIXTURES_CLEANUP robotteam_postgres)

gtest_discover_tests(storage_tests DISCOVERY_TIMEOUT 30
  PROPERTIES FIXTURES_REQUIRED robotteam_postgres ENVIRONMENT "${ROBOTTEAM_POSTGRES_TEST_ENV}")
