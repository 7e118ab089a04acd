add_executable(vision_tests
  config_test.cc
  locator_test.cc
  locate_tool_test.cc
  stages_test.cc
  label_layout_test.cc
)
target_link_libraries(vision_tests PRIVATE rt_vision opencv_core opencv_imgproc opencv_calib3d
                      nlohmann_json::nlohmann_json GTest::gmock GTest::gtest_main)
robotteam_warnings(vision_tests)
gtest_discover_tests(vision_tests DISCOVERY_TIMEOUT 60)
