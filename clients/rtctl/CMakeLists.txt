add_executable(rtctl main.cc)
target_link_libraries(rtctl PRIVATE rt_server rt_model_artifact rt_training rt_synth rt_core CLI11::CLI11)
robotteam_warnings(rtctl)
