add_executable(nn_tests
  conv3d_test.cc
  kernels_test.cc
  layers_test.cc
  model_test.cc
  optimizer_test.cc
  thread_pool_test.cc
)
target_link_libraries(nn_tests PRIVATE rt_nn GTest::gmock GTest::gtest_main)
robotteam_warnings(nn_tests)
gtest_discover_tests(nn_tests DISCOVERY_TIMEOUT 30)
