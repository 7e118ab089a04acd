# All wire contracts compile into one library, rt_proto, so that generated code (slow to build)
# is compiled once. protoc and grpc_cpp_plugin run at build time from Debian's packages.
set(ROBOTTEAM_PROTOS
  grpc/health/v1/health.proto
  robotteam/v1/common.proto
  robotteam/v1/model.proto
  robotteam/v1/demostore.proto
  robotteam/v1/trainer.proto
  robotteam/v1/predictor.proto
  robotteam/v1/gateway.proto
)
set(GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${GEN_DIR})

set(GEN_SOURCES)
foreach(proto ${ROBOTTEAM_PROTOS})
  get_filename_component(dir ${proto} DIRECTORY)
  get_filename_component(stem ${proto} NAME_WE)
  set(outs
    ${GEN_DIR}/${dir}/${stem}.pb.cc ${GEN_DIR}/${dir}/${stem}.pb.h
    ${GEN_DIR}/${dir}/${stem}.grpc.pb.cc ${GEN_DIR}/${dir}/${stem}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${outs}
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --proto_path=${Protobuf_INCLUDE_DIRS}
      --cpp_out=${GEN_DIR}
      --grpc_out=${GEN_DIR}
      --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
      ${proto}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${proto} protobuf::protoc gRPC::grpc_cpp_plugin
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
    COMMENT "protoc ${proto}"
    VERBATIM)
  list(APPEND GEN_SOURCES ${outs})
endforeach()

add_library(rt_proto STATIC ${GEN_SOURCES})
target_include_directories(rt_proto PUBLIC ${GEN_DIR})
target_link_libraries(rt_proto PUBLIC gRPC::grpc++ protobuf::libprotobuf)
# The .proto sources ship with the binaries' docs; tools such as grpcurl can also use them
# directly (-import-path proto -proto robotteam/v1/demostore.proto).
