# ddm::proto: the C++ code generated from the wire contract (ddm/v1) and the server's on-disk
# formats (ddm/storage/v1) and the standard health protocol (grpc/health/v1), with protoc and the gRPC C++ plugin.
set(DDM_PROTOS ddm/v1/segmentation.proto ddm/storage/v1/storage.proto
               grpc/health/v1/health.proto)
set(DDM_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${DDM_PROTO_OUT})
set(DDM_PROTO_SOURCES)
foreach(proto ${DDM_PROTOS})
  string(REGEX REPLACE "\\.proto$" "" base ${proto})
  set(outputs ${DDM_PROTO_OUT}/${base}.pb.cc ${DDM_PROTO_OUT}/${base}.pb.h
              ${DDM_PROTO_OUT}/${base}.grpc.pb.cc ${DDM_PROTO_OUT}/${base}.grpc.pb.h
              ${DDM_PROTO_OUT}/${base}_mock.grpc.pb.h)
  add_custom_command(
    OUTPUT ${outputs}
    COMMAND protobuf::protoc
    ARGS --proto_path=${CMAKE_CURRENT_SOURCE_DIR} --cpp_out=${DDM_PROTO_OUT}
         --grpc_out=generate_mock_code=true:${DDM_PROTO_OUT}
         --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
         ${CMAKE_CURRENT_SOURCE_DIR}/${proto}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${proto} ${DDM_PROTOS_DEPS} protobuf::protoc
    COMMENT "protoc ${proto}")
  list(APPEND DDM_PROTO_SOURCES ${outputs})
  list(APPEND DDM_PROTOS_DEPS ${CMAKE_CURRENT_SOURCE_DIR}/${proto})
endforeach()

add_library(ddm_proto ${DDM_PROTO_SOURCES})
add_library(ddm::proto ALIAS ddm_proto)
target_include_directories(ddm_proto PUBLIC ${DDM_PROTO_OUT})
target_link_libraries(ddm_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)

# What the server and the client share about the wire: the payload checksum (SHA-256 over
# OpenSSL), grid ↔ frame conversion, label runs, the status mapping and the names' text check.
add_library(ddm_wire wire/src/grid.cc wire/src/label_runs.cc wire/src/sha256.cc wire/src/status.cc
                     wire/src/text.cc)
add_library(ddm::wire ALIAS ddm_wire)
target_include_directories(ddm_wire PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/wire/include)
target_link_libraries(ddm_wire PUBLIC ddm_proto ddm::volume absl::status absl::statusor
                                      absl::strings PRIVATE OpenSSL::Crypto)
