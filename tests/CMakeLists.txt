# Tests mirror the source tree: tests/engine for ddm::engine; tests/bench for benchmarks.
add_subdirectory(engine)
if(DDM_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
