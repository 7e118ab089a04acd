add_executable(robots_tests
  allocation_test.cc
  arm_test.cc
  geometry_test.cc
  material_test.cc
  navigation_test.cc
  team_test.cc
)
target_link_libraries(robots_tests PRIVATE rt_robots GTest::gmock GTest::gtest_main)
robotteam_warnings(robots_tests)
gtest_discover_tests(robots_tests DISCOVERY_TIMEOUT 30)
