# Tests mirror the source tree: tests/engine for ddm::engine, tests/proto for the wire code shared
# by the server and the client, tests/server for ddm::server;
# tests/bench for benchmarks.
include(GoogleTest)

# Per-test time limit, s: Debug and sanitizer builds of CGAL code run several times slower (the
# sanitizer presets raise it).
if(CMAKE_BUILD_TYPE STREQUAL "Debug")
  set(DDM_TEST_TIMEOUT 1800 CACHE STRING "Per-test time limit, s")
else()
  set(DDM_TEST_TIMEOUT 300 CACHE STRING "Per-test time limit, s")
endif()

# The TSan run covers the multi-threaded parts (server and client); the engine is single-threaded
# per session and its tests run under ASan + UBSan.
if(NOT DDM_SANITIZER STREQUAL "tsan")
  add_subdirectory(engine)
  add_subdirectory(fuzz)
endif()
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(client)
if(NOT DDM_SANITIZER)
  add_subdirectory(deploy)
endif()
if(DDM_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
