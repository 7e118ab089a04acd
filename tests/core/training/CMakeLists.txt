add_executable(training_tests training_test.cc ordering_rules_test.cc model_input_test.cc
  search_test.cc holdout_test.cc strategy_mixture_test.cc learned_strategies_test.cc)
target_link_libraries(training_tests PRIVATE rt_training GTest::gmock GTest::gtest_main)
robotteam_warnings(training_tests)
gtest_discover_tests(training_tests DISCOVERY_TIMEOUT 30)
