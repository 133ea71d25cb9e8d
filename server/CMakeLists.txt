# ddm::server. core/: the session manager, volume store, checkpoints and the one proto
# conversion unit (plain C++ and protobuf messages, no gRPC). rpc/: the thin gRPC layer.
add_library(ddm_server_core
  core/files.cc
  core/proto_convert.cc
  core/session.cc
  core/session_manager.cc
  core/snapshot_buffer.cc
  core/volume_store.cc
)
add_library(ddm::server_core ALIAS ddm_server_core)
target_include_directories(ddm_server_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/core)
target_link_libraries(ddm_server_core
  PUBLIC ddm::engine ddm::proto ddm::wire absl::status absl::statusor absl::synchronization absl::time
         absl::strings absl::flat_hash_map Threads::Threads
)
target_compile_options(ddm_server_core PRIVATE -Wall -Wextra -Wno-unused-parameter)

add_library(ddm_server_rpc
  rpc/auth.cc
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
target_link_libraries(ddm-server PRIVATE ddm::server_rpc absl::flags absl::flags_parse
                                         absl::flags_usage)
