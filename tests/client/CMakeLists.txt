# Tests of the client: its parts, and `ddm` end to end against a real ddm-server process.
add_executable(seeds_test seeds_test.cc)
target_link_libraries(seeds_test PRIVATE ddm_cli GTest::gmock GTest::gtest_main)
gtest_discover_tests(seeds_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})

add_executable(cli_test cli_test.cc)
target_link_libraries(cli_test PRIVATE ddm::volume ddm::engine GTest::gmock GTest::gtest_main)
target_compile_definitions(cli_test PRIVATE
  DDM_SERVER_BINARY="$<TARGET_FILE:ddm-server>" DDM_CLI_BINARY="$<TARGET_FILE:ddm>"
  DDM_VTP_COUNTS="${CMAKE_CURRENT_SOURCE_DIR}/vtp_counts.py"
  DDM_PARAVIEW_FILES="${CMAKE_CURRENT_SOURCE_DIR}/paraview_files_check.py"
  DDM_DICOM_SEG_CHECK="${CMAKE_CURRENT_SOURCE_DIR}/dicom_seg_check.py")
add_dependencies(cli_test ddm-server ddm)
gtest_discover_tests(cli_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})

# The Python package (pip-installed into a venv over Debian's grpcio, protobuf and numpy), its
# example and its API against a real server.
add_test(NAME python_example_segments_a_phantom
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/python_example_test.py
                 $<TARGET_FILE:ddm-server> ${PROJECT_SOURCE_DIR}/client/python
                 ${PROJECT_SOURCE_DIR}/proto ${CMAKE_CURRENT_BINARY_DIR}/python_example)
set_tests_properties(python_example_segments_a_phantom PROPERTIES TIMEOUT 300)

# The README's main job, deploy/demo.sh, end to end (it runs build/release's binaries, so not in
# the sanitizer builds).
if(NOT DDM_SANITIZER)
  add_test(NAME readme_demo_segments_the_tori
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/demo_test.py
                   ${PROJECT_SOURCE_DIR}/deploy/demo.sh ${CMAKE_CURRENT_BINARY_DIR}/readme_demo)
  set_tests_properties(readme_demo_segments_the_tori PROPERTIES TIMEOUT 600)
  # Default flags from one seed (release only): the real-scan path, the brain on the head
  # phantom (about 10 s of evolution), three materials on it (CSF, grey and white matter from
  # a seed each: about 2 min), the brain from its seed and six background clicks on the skull
  # (the seeds compete on the voxels first: about 1 min), the brain of a real T1 scan (Colin27,
  # from Debian's mricron-data) from its seed and eight background clicks (about 70 s), and the
  # linked tori at 128³ (5 s).
  foreach(case head head3 head_bg ch2_bg tori128)
    add_test(NAME default_flags_${case}
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/default_flags_test.py ${case}
                     $<TARGET_FILE:ddm-server> $<TARGET_FILE:ddm>
                     ${CMAKE_CURRENT_BINARY_DIR}/default_flags_${case})
    set_tests_properties(default_flags_${case} PROPERTIES TIMEOUT 900)
  endforeach()
  # The live viewer in Debian's headless chromium (WebGL by SwiftShader), driven by puppeteer-core
  # (npm, installed by deploy/install-deps.sh): snapshots arrive, the mesh is drawn, a click on a
  # slice adds a seed. The screenshot stays in the build tree (viewer_screenshot.png).
  add_test(NAME viewer_page_click_adds_a_seed
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/viewer_test.py $<TARGET_FILE:ddm>
                   $<TARGET_FILE:ddm-server> ${CMAKE_CURRENT_BINARY_DIR}/viewer_screenshot.png
                   ${DDM_VIEWER_NODE_MODULES})
  set_tests_properties(viewer_page_click_adds_a_seed PROPERTIES TIMEOUT 600)
endif()

# The viewer's web server through a real HTTP client (cpp-httplib) against a real ddm-server.
add_executable(view_server_test view_server_test.cc)
target_link_libraries(view_server_test PRIVATE ddm_view ddm::volume PkgConfig::HTTPLIB
                                               GTest::gmock GTest::gtest_main)
target_compile_definitions(view_server_test PRIVATE DDM_SERVER_BINARY="$<TARGET_FILE:ddm-server>")
add_dependencies(view_server_test ddm-server)
gtest_discover_tests(view_server_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})

add_executable(client_test client_test.cc)
target_link_libraries(client_test PRIVATE ddm::client GTest::gmock GTest::gtest_main)
gtest_discover_tests(client_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})

add_executable(label_files_test label_files_test.cc)
target_link_libraries(label_files_test PRIVATE ddm_cli GTest::gmock GTest::gtest_main)
gtest_discover_tests(label_files_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})

# DICOM series and SEG written by the client, read back by DCMTK and pydicom, checked by dciodvfy.
add_executable(dicom_seg_test dicom_seg_test.cc)
target_link_libraries(dicom_seg_test PRIVATE ddm_cli ddm::volume DCMTK::dcmseg DCMTK::dcmfg
                                             DCMTK::dcmiod DCMTK::dcmdata DCMTK::oflog
                                             DCMTK::ofstd GTest::gmock GTest::gtest_main)
target_compile_definitions(dicom_seg_test PRIVATE
  DDM_DICOM_SEG_CHECK="${CMAKE_CURRENT_SOURCE_DIR}/dicom_seg_check.py")
gtest_discover_tests(dicom_seg_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})
