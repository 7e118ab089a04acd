add_library(rt_gateway STATIC team_control.cc job_log.cc manual_sessions.cc event_mapping.cc
  gateway_service.cc camera_map.cc)
target_link_libraries(rt_gateway PUBLIC rt_server rt_robots rt_vision PRIVATE opencv_videoio)
robotteam_warnings(rt_gateway)

add_executable(gateway main.cc)
target_link_libraries(gateway PRIVATE rt_gateway rt_robotsim rt_service_main CLI11::CLI11)
robotteam_warnings(gateway)
