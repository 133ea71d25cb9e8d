# Tests of the client: its parts, and `ddm` end to end against a real ddm-server process.
add_executable(seeds_test seeds_test.cc)
target_link_libraries(seeds_test PRIVATE ddm_cli GTest::gmock GTest::gtest_main)
gtest_discover_tests(seeds_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})

add_executable(cli_test cli_test.cc)
target_link_libraries(cli_test PRIVATE ddm::volume ddm::engine GTest::gmock GTest::gtest_main)
target_compile_definitions(cli_test PRIVATE
  DDM_SERVER_BINARY="$<TARGET_FILE:ddm-server>" DDM_CLI_BINARY="$<TARGET_FILE:ddm>"
  DDM_VTP_COUNTS="${CMAKE_CURRENT_SOURCE_DIR}/vtp_counts.py")
add_dependencies(cli_test ddm-server ddm)
gtest_discover_tests(cli_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})
