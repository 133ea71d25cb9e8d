add_executable(volume_io_test volume_io_test.cc)
target_include_directories(volume_io_test SYSTEM PRIVATE ${ITK_INCLUDE_DIRS})
target_link_libraries(volume_io_test PRIVATE ddm::volume ${ITK_LIBRARIES} GTest::gmock
                                             GTest::gtest_main)
gtest_discover_tests(volume_io_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})

add_executable(format_check_test format_check_test.cc)
target_link_libraries(format_check_test PRIVATE ddm::volume ZLIB::ZLIB GTest::gmock
                                                GTest::gtest_main)
gtest_discover_tests(format_check_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})

add_executable(head_phantom_test head_phantom_test.cc)
target_link_libraries(head_phantom_test PRIVATE ddm::volume GTest::gmock GTest::gtest_main)
gtest_discover_tests(head_phantom_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})

add_executable(filters_test filters_test.cc)
target_include_directories(filters_test SYSTEM PRIVATE ${ITK_INCLUDE_DIRS})
target_link_libraries(filters_test PRIVATE ddm::volume ${ITK_LIBRARIES} GTest::gtest_main)
gtest_discover_tests(filters_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})

add_executable(nifti_voxels_test nifti_voxels_test.cc)
target_include_directories(nifti_voxels_test SYSTEM PRIVATE ${ITK_INCLUDE_DIRS})
target_link_libraries(nifti_voxels_test PRIVATE ddm::volume ${ITK_LIBRARIES} ZLIB::ZLIB GTest::gmock
                                                GTest::gtest_main)
gtest_discover_tests(nifti_voxels_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})

add_executable(overlay_test overlay_test.cc)
target_include_directories(overlay_test SYSTEM PRIVATE ${ITK_INCLUDE_DIRS})
target_link_libraries(overlay_test PRIVATE ddm::volume ${ITK_LIBRARIES} GTest::gtest_main)
gtest_discover_tests(overlay_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})
