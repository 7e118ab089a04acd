add_library(rt_demostore STATIC demostore_service.cc)
target_link_libraries(rt_demostore PUBLIC rt_server rt_storage)
robotteam_warnings(rt_demostore)

add_executable(demostore main.cc)
target_link_libraries(demostore PRIVATE rt_demostore rt_service_main CLI11::CLI11)
robotteam_warnings(demostore)

# Not a test: figures for docs/benchmarks.md.
add_executable(demostore_benchmark demostore_benchmark.cc)
target_link_libraries(demostore_benchmark PRIVATE rt_demostore CLI11::CLI11)
robotteam_warnings(demostore_benchmark)
