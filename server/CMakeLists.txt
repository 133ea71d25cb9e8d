# ddm::server. core/: the session manager, volume store, checkpoints and the one proto
# conversion unit (plain C++ and protobuf messages, no gRPC). rpc/: the thin gRPC layer.
add_library(ddm_server_core
  core/decimate.cc
  core/files.cc
  core/proto_convert.cc
  core/session.cc
  core/session_manager.cc
  core/sha256.cc
  core/snapshot_buffer.cc
  core/volume_store.cc
)
add_library(ddm::server_core ALIAS ddm_server_core)
target_include_directories(ddm_server_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/core)
target_link_libraries(ddm_server_core
  PUBLIC ddm::engine ddm::proto absl::status absl::statusor absl::synchronization absl::time
         absl::strings absl::flat_hash_map Threads::Threads
  PRIVATE OpenSSL::Crypto)
target_compile_options(ddm_server_core PRIVATE -Wall -Wextra -Wno-unused-parameter)
