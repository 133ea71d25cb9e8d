# Tests mirror the source tree: tests/engine for ddm::engine, tests/server for ddm::server;
# tests/bench for benchmarks.
include(GoogleTest)

# Per-test time limit, s: Debug (+ASan) builds of CGAL code run an order of magnitude slower.
if(CMAKE_BUILD_TYPE STREQUAL "Debug")
  set(DDM_TEST_TIMEOUT 1800)
else()
  set(DDM_TEST_TIMEOUT 300)
endif()

add_subdirectory(engine)
add_subdirectory(server)
add_subdirectory(client)
add_subdirectory(deploy)
if(DDM_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
