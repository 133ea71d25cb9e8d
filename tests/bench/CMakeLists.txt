# Benchmarks (Release): ddm_bench prints Markdown tables; see tests/bench/README.md.
add_executable(ddm_bench ddm_bench.cc)
target_link_libraries(ddm_bench PRIVATE ddm::engine CGAL::CGAL absl::flags absl::flags_parse
                                        absl::strings absl::str_format)
