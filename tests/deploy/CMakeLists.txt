# deploy/: docker-compose accepts the compose file (Debian's docker-compose validates it without
# an engine), and run-local.sh starts the built services in order and stops them all.
add_test(NAME deploy.ComposeConfigAndRunLocal
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run_test.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
set_tests_properties(deploy.ComposeConfigAndRunLocal PROPERTIES TIMEOUT 180 LABELS "deploy")
