# Wire <-> core conversion: protobuf messages only, no gRPC, so that the fuzz targets of the
# sanitizer (UNIT_ONLY) build can link it.
add_library(rt_convert STATIC convert.cc)
target_link_libraries(rt_convert PUBLIC rt_core rt_proto_messages)
robotteam_warnings(rt_convert)

# The model artifact format, shared by the trainer and the predictor (no gRPC either).
add_library(rt_model_artifact STATIC model_artifact.cc metrics.cc)
target_link_libraries(rt_model_artifact PUBLIC rt_nn rt_training rt_convert rt_proto_messages)
robotteam_warnings(rt_model_artifact)

if(NOT ROBOTTEAM_UNIT_ONLY)
  # The bootstrap every service runs on, with its Prometheus metrics (Debian's prometheus-cpp).
  find_package(prometheus-cpp CONFIG REQUIRED)
  # Durable files and the named records with their logs (logged_records.h): protobuf messages,
  # no gRPC.
  add_library(rt_records STATIC logged_records.cc files.cc)
  target_link_libraries(rt_records PUBLIC rt_core rt_convert spdlog::spdlog protobuf::libprotobuf)
  robotteam_warnings(rt_records)

  add_library(rt_server STATIC server.cc client.cc auth.cc store_client.cc limits.cc
    service_metrics.cc)
  target_link_libraries(rt_server
    PUBLIC rt_core rt_convert rt_records rt_proto gRPC::grpc++ spdlog::spdlog prometheus-cpp::core
    PRIVATE gRPC::grpc++_reflection CLI11::CLI11 absl::synchronization)
  robotteam_warnings(rt_server)

  # The entry point of the services' mains (service_main.h): rt_nn for the kernel check.
  add_library(rt_service_main STATIC service_main.cc)
  target_link_libraries(rt_service_main PUBLIC rt_server CLI11::CLI11 PRIVATE rt_nn)
  robotteam_warnings(rt_service_main)
endif()
