# All wire contracts compile into two libraries, so that generated code (slow to build) is
# compiled once: rt_proto_messages (the messages, protobuf only) and rt_proto (the gRPC service
# stubs on top). A UNIT_ONLY build (the sanitizer and fuzz build) has no gRPC and builds only the
# messages. protoc and grpc_cpp_plugin run at build time from Debian's packages.
set(ROBOTTEAM_PROTOS
  grpc/health/v1/health.proto
  robotteam/v1/common.proto
  robotteam/v1/model.proto
  robotteam/v1/demostore.proto
  robotteam/v1/trainer.proto
  robotteam/v1/predictor.proto
  robotteam/v1/gateway.proto
  robotteam/v1/robotcell.proto
)
set(GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${GEN_DIR})

set(MESSAGE_SOURCES)
set(GRPC_SOURCES)
foreach(proto ${ROBOTTEAM_PROTOS})
  get_filename_component(dir ${proto} DIRECTORY)
  get_filename_component(stem ${proto} NAME_WE)
  # One protoc run per library, so that no generated file is the output of two targets' rules.
  set(outs ${GEN_DIR}/${dir}/${stem}.pb.cc ${GEN_DIR}/${dir}/${stem}.pb.h)
  add_custom_command(
    OUTPUT ${outs}
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --proto_path=${Protobuf_INCLUDE_DIRS}
      --cpp_out=${GEN_DIR}
      ${proto}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${proto} protobuf::protoc
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
    COMMENT "protoc ${proto}"
    VERBATIM)
  list(APPEND MESSAGE_SOURCES ${outs})
  if(NOT ROBOTTEAM_UNIT_ONLY)
    set(grpc_outs ${GEN_DIR}/${dir}/${stem}.grpc.pb.cc ${GEN_DIR}/${dir}/${stem}.grpc.pb.h)
    add_custom_command(
      OUTPUT ${grpc_outs}
      COMMAND protobuf::protoc
        --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
        --proto_path=${Protobuf_INCLUDE_DIRS}
        --grpc_out=${GEN_DIR}
        --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
        ${proto}
      DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${proto} protobuf::protoc gRPC::grpc_cpp_plugin
      WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
      COMMENT "protoc (grpc) ${proto}"
      VERBATIM)
    list(APPEND GRPC_SOURCES ${grpc_outs})
  endif()
endforeach()

add_library(rt_proto_messages STATIC ${MESSAGE_SOURCES})
target_include_directories(rt_proto_messages PUBLIC ${GEN_DIR})
target_link_libraries(rt_proto_messages PUBLIC protobuf::libprotobuf)

if(NOT ROBOTTEAM_UNIT_ONLY)
  add_library(rt_proto STATIC ${GRPC_SOURCES})
  target_link_libraries(rt_proto PUBLIC rt_proto_messages gRPC::grpc++)
endif()
# The .proto sources ship with the binaries' docs; tools such as grpcurl can also use them
# directly (-import-path proto -proto robotteam/v1/demostore.proto).
