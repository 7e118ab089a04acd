add_executable(core_tests
  generate_test.cc
  jsonl_test.cc
  replay_test.cc
  state_test.cc
  status_test.cc
  structure_test.cc
  workspace_test.cc
)
target_link_libraries(core_tests PRIVATE rt_core GTest::gmock GTest::gtest_main)
robotteam_warnings(core_tests)
gtest_discover_tests(core_tests DISCOVERY_TIMEOUT 30)
target_sources(core_tests PRIVATE sha256_test.cc order_agreement_test.cc)
add_subdirectory(nn)
add_subdirectory(synth)
add_subdirectory(training)
add_subdirectory(planning)
add_subdirectory(robots)
add_subdirectory(vision)
