# The bootstrap every service runs on.
add_library(rt_server STATIC server.cc client.cc auth.cc convert.cc store_client.cc files.cc)
target_link_libraries(rt_server
  PUBLIC rt_core rt_proto gRPC::grpc++ spdlog::spdlog
  PRIVATE gRPC::grpc++_reflection CLI11::CLI11)
robotteam_warnings(rt_server)

# The model artifact format, shared by the trainer and the predictor.
add_library(rt_model_artifact STATIC model_artifact.cc metrics.cc)
target_link_libraries(rt_model_artifact PUBLIC rt_nn rt_training rt_server rt_proto)
robotteam_warnings(rt_model_artifact)
