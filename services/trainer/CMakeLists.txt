add_library(rt_trainer STATIC job_manager.cc trainer_service.cc training_config.cc)
target_link_libraries(rt_trainer PUBLIC rt_server rt_model_artifact rt_training)
robotteam_warnings(rt_trainer)

add_executable(trainer main.cc)
target_link_libraries(trainer PRIVATE rt_trainer rt_service_main CLI11::CLI11)
robotteam_warnings(trainer)
