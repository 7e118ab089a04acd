add_library(rt_predictor STATIC model_source.cc predictor_service.cc)
target_link_libraries(rt_predictor PUBLIC rt_server rt_model_artifact rt_planning)
robotteam_warnings(rt_predictor)

add_executable(predictor main.cc)
target_link_libraries(predictor PRIVATE rt_predictor rt_service_main CLI11::CLI11)
robotteam_warnings(predictor)

# Not a test: figures for docs/benchmarks.md.
add_executable(predictor_benchmark predictor_benchmark.cc)
target_link_libraries(predictor_benchmark PRIVATE rt_predictor rt_demostore rt_synth CLI11::CLI11)
robotteam_warnings(predictor_benchmark)
