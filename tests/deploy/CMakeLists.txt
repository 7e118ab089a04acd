# deploy/: docker-compose accepts the compose file (Debian's docker-compose validates it without
# an engine), and run-local.sh starts the built services in order and stops them all.
add_test(NAME deploy.ComposeConfigAndRunLocal
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run_test.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
set_tests_properties(deploy.ComposeConfigAndRunLocal PROPERTIES TIMEOUT 180 LABELS "deploy")

# deploy/run-replicas.sh on loopback: two demostores on one PostgreSQL and two predictors behind
# nginx; reads through each replica, a model on every predictor, and one demostore killed in the
# middle of a load of submits losing nothing (replicas_test.sh). Skipped (77) without nginx or a
# PostgreSQL server.
add_test(NAME deploy.ReplicasBehindBalancer
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/replicas_test.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
set_tests_properties(deploy.ReplicasBehindBalancer PROPERTIES TIMEOUT 180 LABELS "deploy"
  SKIP_RETURN_CODE 77)

# deploy/k8s validated offline against the Kubernetes schemas that the npm package
# kubernetes-models ships (tests/deploy/k8s/validate.mjs), and a broken copy refused. Skipped (77)
# without node and npm.
add_test(NAME deploy.K8sManifestsValidate
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/k8s_manifests_test.sh)
set_tests_properties(deploy.K8sManifestsValidate PROPERTIES TIMEOUT 120 LABELS "deploy"
  SKIP_RETURN_CODE 77)

# The replica test's load of single submits, on the product's retrying channel (MakeChannel).
add_executable(replica_load replica_load.cc)
target_link_libraries(replica_load PRIVATE rt_server rt_core CLI11::CLI11)
robotteam_warnings(replica_load)
