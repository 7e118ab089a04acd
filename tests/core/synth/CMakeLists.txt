add_executable(synth_tests
  crowd_test.cc
  dataset_test.cc
  demonstrator_test.cc
  reference_test.cc
  structures_test.cc
)
target_link_libraries(synth_tests PRIVATE rt_synth GTest::gmock GTest::gtest_main)
robotteam_warnings(synth_tests)
gtest_discover_tests(synth_tests DISCOVERY_TIMEOUT 30)
