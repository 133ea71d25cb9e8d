add_executable(label_runs_test label_runs_test.cc)
target_link_libraries(label_runs_test PRIVATE ddm::wire GTest::gmock GTest::gtest_main)
gtest_discover_tests(label_runs_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})
