add_library(rt_test_util STATIC grpc_test_util.cc)
target_link_libraries(rt_test_util PUBLIC gRPC::grpc++ PRIVATE gRPC::grpc++_reflection protobuf::libprotobuf)
target_include_directories(rt_test_util PUBLIC ${PROJECT_SOURCE_DIR})
robotteam_warnings(rt_test_util)

add_executable(bootstrap_tests bootstrap_test.cc files_test.cc)
target_link_libraries(bootstrap_tests PRIVATE rt_server rt_test_util absl::synchronization GTest::gmock
  GTest::gtest_main)
robotteam_warnings(bootstrap_tests)
gtest_discover_tests(bootstrap_tests DISCOVERY_TIMEOUT 60)

# The named records with their logs (services/common/logged_records.h), on real files; no gRPC.
add_executable(logged_records_tests logged_records_test.cc)
target_link_libraries(logged_records_tests PRIVATE rt_records GTest::gmock GTest::gtest_main)
target_include_directories(logged_records_tests PRIVATE ${PROJECT_SOURCE_DIR})
robotteam_warnings(logged_records_tests)
gtest_discover_tests(logged_records_tests DISCOVERY_TIMEOUT 30)

# On SQLite and on PostgreSQL: the run's cluster is tests/storage's CTest fixture.
find_package(PostgreSQL REQUIRED)
add_executable(demostore_tests demostore_test.cc)
target_link_libraries(demostore_tests PRIVATE rt_demostore rt_test_util PostgreSQL::PostgreSQL
  GTest::gmock GTest::gtest_main)
target_compile_definitions(demostore_tests PRIVATE
  ROBOTTEAM_POSTGRES_CLUSTER_SCRIPT="${PROJECT_SOURCE_DIR}/tests/storage/postgres_cluster.sh")
robotteam_warnings(demostore_tests)
gtest_discover_tests(demostore_tests DISCOVERY_TIMEOUT 60
  PROPERTIES FIXTURES_REQUIRED robotteam_postgres ENVIRONMENT "${ROBOTTEAM_POSTGRES_TEST_ENV}")

# Prometheus metrics scraped over HTTP, in-process and from the demostore binary.
add_executable(metrics_tests metrics_test.cc)
target_link_libraries(metrics_tests PRIVATE rt_demostore rt_test_util GTest::gmock GTest::gtest_main)
target_compile_definitions(metrics_tests PRIVATE DEMOSTORE_BINARY="$<TARGET_FILE:demostore>")
add_dependencies(metrics_tests demostore)
robotteam_warnings(metrics_tests)
gtest_discover_tests(metrics_tests DISCOVERY_TIMEOUT 60)

# Debian's Prometheus scrapes the four services during a short story (skipped, 77, without it).
add_test(NAME Metrics.PrometheusScrapesTheFourServices
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/prometheus_scrape_test.sh
    $<TARGET_FILE:demostore> $<TARGET_FILE:trainer> $<TARGET_FILE:predictor>
    $<TARGET_FILE:gateway> $<TARGET_FILE:rtctl>)
set_tests_properties(Metrics.PrometheusScrapesTheFourServices PROPERTIES TIMEOUT 120
  SKIP_RETURN_CODE 77)

add_executable(demostore_crash_tests demostore_crash_test.cc)
target_link_libraries(demostore_crash_tests PRIVATE rt_storage rt_server rt_test_util GTest::gmock GTest::gtest_main)
target_compile_definitions(demostore_crash_tests PRIVATE DEMOSTORE_BINARY="$<TARGET_FILE:demostore>")
add_dependencies(demostore_crash_tests demostore)
robotteam_warnings(demostore_crash_tests)
gtest_discover_tests(demostore_crash_tests DISCOVERY_TIMEOUT 60)

# rtctl against a real demostore process: import/export round trip of a 300-structure file, and
# a file with one bad line refused whole.
add_test(NAME RtctlStore.ImportExportRoundTripAndBadLine
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/rtctl_store_test.sh
    $<TARGET_FILE:demostore> $<TARGET_FILE:rtctl>)
set_tests_properties(RtctlStore.ImportExportRoundTripAndBadLine PROPERTIES TIMEOUT 300)

# rtctl export from a demostore on SQLite and import into one on PostgreSQL (the run's cluster)
# round-trips; skipped (77) without a PostgreSQL server.
add_test(NAME RtctlStore.ExportFromSqliteImportIntoPostgresRoundTrips
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/rtctl_store_backends_test.sh
    $<TARGET_FILE:demostore> $<TARGET_FILE:rtctl> ${PROJECT_SOURCE_DIR}/tests/storage/postgres_cluster.sh)
set_tests_properties(RtctlStore.ExportFromSqliteImportIntoPostgresRoundTrips PROPERTIES TIMEOUT 300
  SKIP_RETURN_CODE 77 FIXTURES_REQUIRED robotteam_postgres
  ENVIRONMENT "${ROBOTTEAM_POSTGRES_TEST_ENV}")

add_executable(model_artifact_tests model_artifact_test.cc)
target_link_libraries(model_artifact_tests PRIVATE rt_model_artifact GTest::gmock GTest::gtest_main)
robotteam_warnings(model_artifact_tests)
gtest_discover_tests(model_artifact_tests DISCOVERY_TIMEOUT 30)

add_executable(rtctl_eval_tests rtctl_eval_test.cc)
target_link_libraries(rtctl_eval_tests PRIVATE rt_demostore rt_model_artifact rt_training rt_test_util
  nlohmann_json::nlohmann_json GTest::gmock GTest::gtest_main)
target_compile_definitions(rtctl_eval_tests PRIVATE RTCTL_BINARY="$<TARGET_FILE:rtctl>")
add_dependencies(rtctl_eval_tests rtctl)
robotteam_warnings(rtctl_eval_tests)
gtest_discover_tests(rtctl_eval_tests DISCOVERY_TIMEOUT 30)

add_executable(auth_matrix_tests auth_matrix_test.cc)
target_link_libraries(auth_matrix_tests PRIVATE rt_demostore rt_trainer rt_predictor rt_gateway rt_synth rt_test_util GTest::gmock GTest::gtest_main)
robotteam_warnings(auth_matrix_tests)
gtest_discover_tests(auth_matrix_tests DISCOVERY_TIMEOUT 30)

add_executable(trainer_tests trainer_test.cc)
target_link_libraries(trainer_tests PRIVATE rt_trainer rt_predictor rt_demostore rt_synth GTest::gmock GTest::gtest_main)
target_include_directories(trainer_tests PRIVATE ${PROJECT_SOURCE_DIR})
robotteam_warnings(trainer_tests)
gtest_discover_tests(trainer_tests DISCOVERY_TIMEOUT 60)

add_executable(predictor_tests predictor_test.cc)
target_link_libraries(predictor_tests PRIVATE rt_predictor rt_demostore rt_synth GTest::gmock GTest::gtest_main)
robotteam_warnings(predictor_tests)
gtest_discover_tests(predictor_tests DISCOVERY_TIMEOUT 60)

# rtctl train/plan/build and the tablet against real processes of all four services.
add_test(NAME RtctlTrainPlan.TrainStreamsProgressRegistersAndPlanBuildsTheStructure
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/rtctl_train_plan_test.sh
    $<TARGET_FILE:demostore> $<TARGET_FILE:trainer> $<TARGET_FILE:predictor>
    $<TARGET_FILE:gateway> $<TARGET_FILE:rtctl> $<TARGET_FILE:tablet>)
set_tests_properties(RtctlTrainPlan.TrainStreamsProgressRegistersAndPlanBuildsTheStructure
  PROPERTIES TIMEOUT 300)

add_executable(gateway_tests gateway_test.cc)
target_link_libraries(gateway_tests PRIVATE rt_gateway rt_robotsim rt_tablet rt_predictor rt_demostore rt_synth GTest::gmock GTest::gtest_main)
robotteam_warnings(gateway_tests)
gtest_discover_tests(gateway_tests DISCOVERY_TIMEOUT 60)
# The same suite with the robots in a robot cell driven over the RobotCell protocol.
gtest_discover_tests(gateway_tests DISCOVERY_TIMEOUT 60 TEST_PREFIX "remote_cell."
  PROPERTIES ENVIRONMENT ROBOTTEAM_TEST_ROBOT_CELL=remote)

add_executable(robotsim_tests robotsim_test.cc)
target_link_libraries(robotsim_tests PRIVATE rt_robotsim GTest::gmock GTest::gtest_main)
target_compile_definitions(robotsim_tests PRIVATE ROBOTSIM_BINARY="$<TARGET_FILE:robotsim>")
add_dependencies(robotsim_tests robotsim)
robotteam_warnings(robotsim_tests)
gtest_discover_tests(robotsim_tests DISCOVERY_TIMEOUT 30)

# Issue 9, item 3: each limit breached over loopback is refused with the limit named.
add_executable(limits_tests limits_test.cc)
target_link_libraries(limits_tests PRIVATE rt_gateway rt_trainer rt_predictor rt_demostore rt_synth GTest::gmock GTest::gtest_main)
robotteam_warnings(limits_tests)
gtest_discover_tests(limits_tests DISCOVERY_TIMEOUT 60)

# Issue 9, item 5: faults across services, with the service binaries as child processes.
add_executable(fault_tests fault_test.cc)
target_link_libraries(fault_tests PRIVATE rt_gateway rt_trainer rt_predictor rt_demostore rt_synth GTest::gmock GTest::gtest_main)
target_compile_definitions(fault_tests PRIVATE
  DEMOSTORE_BINARY="$<TARGET_FILE:demostore>" TRAINER_BINARY="$<TARGET_FILE:trainer>"
  PREDICTOR_BINARY="$<TARGET_FILE:predictor>" GATEWAY_BINARY="$<TARGET_FILE:gateway>")
add_dependencies(fault_tests demostore trainer predictor gateway)
robotteam_warnings(fault_tests)
gtest_discover_tests(fault_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)

# The retry policy of the services' and rtctl's channels (services/common/client.h): every
# proto method classified, and reads retried, non-idempotent calls sent once, over loopback,
# from a channel of its own and from rtctl.
add_executable(client_retry_tests client_retry_test.cc)
target_link_libraries(client_retry_tests PRIVATE rt_server nlohmann_json::nlohmann_json
  GTest::gmock GTest::gtest_main)
target_compile_definitions(client_retry_tests PRIVATE ROBOTTEAM_PROTO_DIR="${PROJECT_SOURCE_DIR}/proto"
  RTCTL_BINARY="$<TARGET_FILE:rtctl>")
add_dependencies(client_retry_tests rtctl)
robotteam_warnings(client_retry_tests)
gtest_discover_tests(client_retry_tests DISCOVERY_TIMEOUT 30)
