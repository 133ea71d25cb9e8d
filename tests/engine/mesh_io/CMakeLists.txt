# The mesh writers, read back by real readers (VTK's, from Debian's python3-vtk9).
add_executable(mesh_writers_test mesh_writers_test.cc)
target_link_libraries(mesh_writers_test PRIVATE ddm::mesh_io GTest::gmock GTest::gtest_main)
target_compile_definitions(mesh_writers_test PRIVATE
  DDM_VTP_DUMP="${CMAKE_CURRENT_SOURCE_DIR}/vtp_dump.py")
gtest_discover_tests(mesh_writers_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})
