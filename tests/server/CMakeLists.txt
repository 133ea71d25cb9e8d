# Tests of ddm::server: the session manager in-process (no gRPC) and the gRPC service against a
# real server on a real port.
function(ddm_server_test name)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ${ARGN} GTest::gmock GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})
endfunction()

ddm_server_test(session_manager_test ddm::server_core)
ddm_server_test(service_test ddm::server_rpc ddm::volume)
# EditSession: in-place seeds, parameters, pause/step, rewinds, restarts, concurrent editors.
ddm_server_test(edit_session_test ddm::server_rpc ddm::volume)
# The decoder's Landlock confinement, in a forked child.
ddm_server_test(sandbox_test ddm::server_core)
# One ctest case per hostile request (code, field named, server alive, nothing left on disk).
ddm_server_test(hostile_battery_test ddm::server_rpc ddm::volume)
# The in-process servers decode uploads with the real ddm-decode; one test swaps in a decoder
# that aborts, segfaults and exhausts its limits on purpose.
add_executable(misbehaving_decoder misbehaving_decoder.cc)
foreach(t session_manager_test service_test hostile_battery_test edit_session_test)
  target_compile_definitions(${t} PRIVATE DDM_DECODE_BINARY="$<TARGET_FILE:ddm-decode>"
                             DDM_MISBEHAVING_DECODER="$<TARGET_FILE:misbehaving_decoder>")
  add_dependencies(${t} ddm-decode misbehaving_decoder)
endforeach()
ddm_server_test(server_process_test ddm::proto ddm::server_core ddm::volume gRPC::grpc++)
target_compile_definitions(server_process_test PRIVATE DDM_SERVER_BINARY="$<TARGET_FILE:ddm-server>")
add_dependencies(server_process_test ddm-server)
# The stand-in decoder misbehaves as an uninstrumented binary would (a sanitizer would report its
# null store or its allocations before the kernel or the limits saw them).
target_compile_options(misbehaving_decoder PRIVATE -fno-sanitize=all)
target_link_options(misbehaving_decoder PRIVATE -fno-sanitize=all)
set_property(TARGET misbehaving_decoder PROPERTY LINK_LIBRARIES "")  # Not the TSan annotations.
