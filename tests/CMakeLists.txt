# Every test binary registers its cases with CTest through gtest_discover_tests, so `ctest` runs
# and reports each case by name.
add_subdirectory(core)
add_subdirectory(storage)
if(NOT ROBOTTEAM_UNIT_ONLY)
  add_subdirectory(services)
  add_subdirectory(node)
  add_subdirectory(browser)
  add_subdirectory(python)
  add_subdirectory(deploy)
  add_subdirectory(simulator)
  add_subdirectory(soak)
endif()
# The fuzz targets: libFuzzer binaries with ROBOTTEAM_FUZZ, corpus replays in the full build.
if(ROBOTTEAM_FUZZ OR NOT ROBOTTEAM_UNIT_ONLY)
  add_subdirectory(fuzz)
endif()
