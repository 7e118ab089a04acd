# The independent Node.js client (reflect_call.mjs) against the services this tree builds: it lists
# them through server reflection, describes them and calls each with JSON, as grpcurl does. The
# test grows with the tree: each service is passed only once its CMake target exists. npm packages
# go to the build folder (npm ci from the committed package-lock.json, re-run only when it changes).
set(RT_NODE_SERVICES demostore=$<TARGET_FILE:demostore>)
foreach(service trainer predictor gateway)
  if(TARGET ${service})
    list(APPEND RT_NODE_SERVICES ${service}=$<TARGET_FILE:${service}>)
  endif()
endforeach()

add_test(NAME node.ReflectionClientListsAndCallsEveryService
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run_test.sh ${CMAKE_CURRENT_BINARY_DIR}/npm
    ${RT_NODE_SERVICES})
set_tests_properties(node.ReflectionClientListsAndCallsEveryService PROPERTIES
  TIMEOUT 180 LABELS "node;client")
