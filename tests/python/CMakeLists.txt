# A tablet-style Python client (Debian's python3-grpcio, stubs generated at test time from the
# protos) that submits a demonstration to a real demostore and reads it back.
add_test(NAME python.TabletClientSubmitsAndReadsBack
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run_test.sh $<TARGET_FILE:demostore>)
set_tests_properties(python.TabletClientSubmitsAndReadsBack PROPERTIES
  TIMEOUT 120 LABELS "python;client")
