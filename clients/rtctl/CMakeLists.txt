# One file per service's commands; rtctl.h holds what they share.
add_executable(rtctl main.cc common.cc store_commands.cc trainer_commands.cc predictor_commands.cc
  gateway_commands.cc camera_commands.cc)
target_link_libraries(rtctl PRIVATE rt_trainer rt_server rt_model_artifact rt_training rt_synth rt_pictures
  rt_vision rt_core nlohmann_json::nlohmann_json CLI11::CLI11)
robotteam_warnings(rtctl)
