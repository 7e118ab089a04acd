add_library(rt_test_util STATIC grpc_test_util.cc)
target_link_libraries(rt_test_util PUBLIC gRPC::grpc++ PRIVATE gRPC::grpc++_reflection protobuf::libprotobuf)
target_include_directories(rt_test_util PUBLIC ${PROJECT_SOURCE_DIR})
robotteam_warnings(rt_test_util)

add_executable(bootstrap_tests bootstrap_test.cc)
target_link_libraries(bootstrap_tests PRIVATE rt_server rt_test_util GTest::gmock GTest::gtest_main)
robotteam_warnings(bootstrap_tests)
gtest_discover_tests(bootstrap_tests DISCOVERY_TIMEOUT 60)

add_executable(demostore_tests demostore_test.cc)
target_link_libraries(demostore_tests PRIVATE rt_demostore rt_test_util GTest::gmock GTest::gtest_main)
robotteam_warnings(demostore_tests)
gtest_discover_tests(demostore_tests DISCOVERY_TIMEOUT 60)
