add_executable(planning_tests planner_test.cc)
target_link_libraries(planning_tests PRIVATE rt_planning GTest::gmock GTest::gtest_main)
robotteam_warnings(planning_tests)
gtest_discover_tests(planning_tests DISCOVERY_TIMEOUT 30)
