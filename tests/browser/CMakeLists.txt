# The browser console (clients/web) in Debian's chromium, headless, against the real four
# services and the console server on loopback. Each test builds the console (npm is never run by
# CMake: clients/web/build.sh does, from the committed package-lock.json) and is skipped, with the
# reason, when chromium or the console's npm packages are missing; scripts/test.sh installs both
# (scripts/install-console-deps.sh), so CI runs them.
foreach(scenario record-data train-build-estop)
  if(scenario STREQUAL "record-data")
    set(name browser.ConsoleBrowserRecordsAndBrowsesData)
  else()
    set(name browser.ConsoleBrowserTrainsBuildsAndStops)
  endif()
  add_test(NAME ${name}
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run_test.sh ${scenario} ${CMAKE_CURRENT_BINARY_DIR}/work
      $<TARGET_FILE:rtctl>
      demostore=$<TARGET_FILE:demostore> trainer=$<TARGET_FILE:trainer>
      predictor=$<TARGET_FILE:predictor> gateway=$<TARGET_FILE:gateway>)
  # RESOURCE_LOCK: both build the console in clients/web/dist; one browser at a time also keeps
  # the two cores for the services.
  set_tests_properties(${name} PROPERTIES TIMEOUT 240 SKIP_RETURN_CODE 77
    RESOURCE_LOCK robotteam_console LABELS "browser;client")
endforeach()
