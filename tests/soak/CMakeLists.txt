# The load and soak program (issue 9, item 4): built with everything, never run by CTest (it runs
# for minutes); docs/reliability.md has its figures and the command.
add_executable(soak_benchmark soak_benchmark.cc)
target_link_libraries(soak_benchmark PRIVATE rt_server rt_synth CLI11::CLI11)
target_include_directories(soak_benchmark PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(soak_benchmark PRIVATE
  DEMOSTORE_BINARY="$<TARGET_FILE:demostore>" TRAINER_BINARY="$<TARGET_FILE:trainer>"
  PREDICTOR_BINARY="$<TARGET_FILE:predictor>" GATEWAY_BINARY="$<TARGET_FILE:gateway>")
robotteam_warnings(soak_benchmark)
