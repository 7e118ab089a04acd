# The simulator's rules, layout, drawing and input scripts, without a window or a store.
add_executable(simulator_tests simulator_test.cc)
target_link_libraries(simulator_tests PRIVATE rt_simulator rt_core opencv_core
  GTest::gmock GTest::gtest_main)
robotteam_warnings(simulator_tests)
# Prefixed so the generic suite names (Session, Layout, ...) cannot clash with other clients'.
gtest_discover_tests(simulator_tests TEST_PREFIX "Simulator." DISCOVERY_TIMEOUT 30)

# End to end, headless: a real demostore, the real window under Xvfb (xvfb-run), driven by an
# input script and by xdotool clicks, checked with rtctl. Needs the packages xvfb and xdotool.
add_test(NAME Simulator.EndToEndUnderXvfb
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/simulator_e2e_test.sh
    $<TARGET_FILE:simulator> $<TARGET_FILE:demostore> $<TARGET_FILE:rtctl>)
set_tests_properties(Simulator.EndToEndUnderXvfb PROPERTIES TIMEOUT 120)
