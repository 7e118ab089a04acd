add_executable(vision_tests
  config_test.cc
  locator_test.cc
  locate_tool_test.cc
  stages_test.cc
  label_layout_test.cc
  image_files_test.cc
)
# opencv_imgcodecs only here: the tests compare LoadImage's pixels with imread's.
target_link_libraries(vision_tests PRIVATE rt_vision opencv_core opencv_imgproc opencv_calib3d
                      opencv_imgcodecs
                      nlohmann_json::nlohmann_json GTest::gmock GTest::gtest_main)
robotteam_warnings(vision_tests)
gtest_discover_tests(vision_tests DISCOVERY_TIMEOUT 60)
