# One executable per test file; every test links the engine and GoogleTest's main.
function(ddm_engine_test name)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ddm::engine GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})
endfunction()

ddm_engine_test(sphere_test)
ddm_engine_test(rigid_motion_test)
ddm_engine_test(topology_test)
ddm_engine_test(mean_curvature_test)
ddm_engine_test(sizing_field_test)
ddm_engine_test(degenerate_input_test)
ddm_engine_test(validation_test)
ddm_engine_test(determinism_test)
ddm_engine_test(checkpoint_test)
ddm_engine_test(step_guarantee_test)
# The engine's internal predicates, tested directly (their header lives in engine/src).
ddm_engine_test(predicates_test)
target_include_directories(predicates_test PRIVATE ${PROJECT_SOURCE_DIR}/engine/src)
target_link_libraries(validation_test PRIVATE GTest::gmock)

# The demo's output parses back with a real VTK reader (Debian's python3-vtk9).
add_test(NAME engine_demo_vtp_readback
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/tools/demo_vtp_readback_test.py
                 $<TARGET_FILE:ddm_engine_demo> ${CMAKE_CURRENT_BINARY_DIR}/demo_readback_out)
set_tests_properties(engine_demo_vtp_readback PROPERTIES TIMEOUT 300)
ddm_engine_test(enright_test)
add_subdirectory(volume)
ddm_engine_test(segmentation_test)
target_link_libraries(segmentation_test PRIVATE GTest::gmock)
ddm_engine_test(covering_seed_test)
ddm_engine_test(interrupt_test)
ddm_engine_test(examples_test)
target_link_libraries(examples_test PRIVATE GTest::gmock)
ddm_engine_test(seed_growth_test)
ddm_engine_test(channels_test)
target_link_libraries(channels_test PRIVATE GTest::gmock)
ddm_engine_test(intensity_model_test)
# The engine's spatial indexes, tested directly (their headers live in engine/src).
ddm_engine_test(box_tree_test)
ddm_engine_test(tet_voxels_test)
target_include_directories(box_tree_test PRIVATE ${PROJECT_SOURCE_DIR}/engine/src)
target_include_directories(tet_voxels_test PRIVATE ${PROJECT_SOURCE_DIR}/engine/src)
