# ddm::server. core/: the session manager, volume store, checkpoints and the one proto
# conversion unit (plain C++ and protobuf messages, no gRPC). rpc/: the thin gRPC layer.
# ddm-decode: decodes one uploaded file in a process of its own (ddm-server runs it under
# limits); decoded_volume is the file it hands back.
add_library(ddm_decoded_volume decode/decode_upload.cc decode/decoded_volume.cc decode/sandbox.cc)
target_include_directories(ddm_decoded_volume PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/decode)
target_link_libraries(ddm_decoded_volume PUBLIC ddm::volume absl::status absl::statusor
                                                absl::strings)
# The decoder links the file IO without DICOM (uploads are single files): its start is shorter.
add_executable(ddm-decode decode/main.cc decode/decode_upload.cc decode/decoded_volume.cc
                          decode/sandbox.cc)
target_include_directories(ddm-decode PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/decode)
target_link_libraries(ddm-decode PRIVATE ddm_volume_files absl::status absl::statusor
                                         absl::strings)
target_compile_options(ddm-decode PRIVATE -Wall -Wextra -Wno-unused-parameter)

add_library(ddm_server_core
  core/decoder.cc
  core/files.cc
  core/proto_convert.cc
  core/session.cc
  core/session_manager.cc
  core/edits.cc
  core/snapshot_buffer.cc
  core/volume_store.cc
)
add_library(ddm::server_core ALIAS ddm_server_core)
target_include_directories(ddm_server_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/core)
target_link_libraries(ddm_server_core
  PUBLIC ddm::engine ddm::proto ddm::wire ddm_decoded_volume absl::status absl::statusor absl::synchronization absl::time
         absl::strings absl::flat_hash_map Threads::Threads
)
target_compile_options(ddm_server_core PRIVATE -Wall -Wextra -Wno-unused-parameter)

add_library(ddm_server_rpc
  rpc/auth.cc
  rpc/call_limits.cc
  rpc/executor.cc
  rpc/server.cc
  rpc/service.cc
)
add_library(ddm::server_rpc ALIAS ddm_server_rpc)
target_include_directories(ddm_server_rpc PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/rpc)
target_link_libraries(ddm_server_rpc
  PUBLIC ddm::server_core gRPC::grpc++ gRPC::grpc++_reflection)
target_compile_options(ddm_server_rpc PRIVATE -Wall -Wextra -Wno-unused-parameter)

# The server binary.
add_executable(ddm-server main.cc)
# ddm-server runs ddm-decode from its own directory.
add_dependencies(ddm-server ddm-decode)
target_link_libraries(ddm-server PRIVATE ddm::server_rpc absl::flags absl::flags_parse
                                         absl::flags_usage)
