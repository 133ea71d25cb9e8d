include(GoogleTest)

# One executable per test file; every test links the engine and GoogleTest's main.
function(ddm_engine_test name)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ddm::engine GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endfunction()

ddm_engine_test(sphere_test)
ddm_engine_test(rigid_motion_test)
ddm_engine_test(topology_test)
ddm_engine_test(mean_curvature_test)
ddm_engine_test(degenerate_input_test)
ddm_engine_test(validation_test)
ddm_engine_test(determinism_test)
target_link_libraries(validation_test PRIVATE GTest::gmock)
