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
ddm_server_test(server_process_test ddm::proto ddm::server_core ddm::volume gRPC::grpc++)
target_compile_definitions(server_process_test PRIVATE DDM_SERVER_BINARY="$<TARGET_FILE:ddm-server>")
add_dependencies(server_process_test ddm-server)
