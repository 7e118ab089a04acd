# The bootstrap every service runs on.
add_library(rt_server STATIC server.cc client.cc auth.cc convert.cc)
target_link_libraries(rt_server
  PUBLIC rt_core rt_proto gRPC::grpc++ spdlog::spdlog
  PRIVATE gRPC::grpc++_reflection CLI11::CLI11)
robotteam_warnings(rt_server)
