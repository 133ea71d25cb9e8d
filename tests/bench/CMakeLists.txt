# Benchmarks (Release): ddm_bench prints Markdown tables; see tests/bench/README.md.
add_executable(ddm_bench ddm_bench.cc)
target_link_libraries(ddm_bench PRIVATE ddm::engine ddm_engine_cgal absl::flags absl::flags_parse
                                        absl::strings absl::str_format)

# ddm vs ITK's level sets on the linked-tori phantom (see tests/bench/README.md).
add_executable(ddm_peer_bench peer_bench.cc)
target_include_directories(ddm_peer_bench SYSTEM PRIVATE ${ITK_INCLUDE_DIRS})
target_link_libraries(ddm_peer_bench PRIVATE ddm::engine ddm::volume ${ITK_LIBRARIES}
                                             absl::flags absl::flags_parse absl::strings
                                             absl::str_format)

# The service over loopback: uploads, first snapshot, streaming, concurrent sessions.
add_executable(ddm_service_bench service_bench.cc)
target_link_libraries(ddm_service_bench PRIVATE ddm::server_rpc ddm::volume absl::flags
                                                absl::flags_parse absl::strings absl::str_format)
