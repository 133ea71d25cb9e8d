# ddm::client: the stub wrapper library; cli/: the `ddm` command-line client. No CGAL: the client
# needs the wire (ddm::proto), images (ddm::volume) and mesh writers (ddm::mesh_io) only.
add_library(ddm_client src/client.cc src/digest_cache.cc src/names.cc)
add_library(ddm::client ALIAS ddm_client)
target_include_directories(ddm_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ddm_client PUBLIC ddm::proto ddm::wire ddm::volume gRPC::grpc++
                                        absl::status absl::statusor absl::synchronization)
target_compile_options(ddm_client PRIVATE -Wall -Wextra -Wno-unused-parameter)

# The `ddm` command-line client: its parts (seeds, outputs, progress) and the binary.
# (flags: the command line's registry, parser and help; seeds: seed and markups files;
# dicom_series, dicom_seg: DICOM written with DCMTK.)
add_library(ddm_cli cli/dicom_seg.cc cli/dicom_series.cc cli/edit_commands.cc cli/flags.cc cli/label_files.cc
                    cli/outputs.cc cli/progress.cc cli/seeds.cc)
target_include_directories(ddm_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cli)
target_link_libraries(ddm_cli PUBLIC ddm::client ddm::mesh_io absl::str_format absl::flags
                                     absl::flags_reflection
                              PRIVATE DCMTK::dcmseg DCMTK::dcmfg DCMTK::dcmiod DCMTK::dcmdata
                                      DCMTK::oflog DCMTK::ofstd)
target_compile_definitions(ddm_cli PRIVATE DDM_VERSION="${PROJECT_VERSION}")
target_compile_options(ddm_cli PRIVATE -Wall -Wextra -Wno-unused-parameter)
# view/: the live viewer's local web server (Debian's cpp-httplib) and its page (view/web).
add_library(ddm_view view/view_server.cc)
target_include_directories(ddm_view PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/view)
target_link_libraries(ddm_view PUBLIC ddm::client PRIVATE PkgConfig::HTTPLIB absl::str_format)
target_compile_options(ddm_view PRIVATE -Wall -Wextra -Wno-unused-parameter)

add_executable(ddm cli/main.cc)
target_link_libraries(ddm PRIVATE ddm_cli ddm_view absl::flags)

# The page's files beside the binary (build/.../client/viewer): ours, and three.js from npm, which
# deploy/install-deps.sh installs under DDM_VIEWER_NODE_MODULES (the build fetches nothing).
set(DDM_VIEWER_NODE_MODULES /opt/ddm-tools/viewer/node_modules CACHE PATH
    "npm packages of the viewer (deploy/install-deps.sh installs them, pinned by client/view/web)")
set(DDM_WEB_SRC ${CMAKE_CURRENT_SOURCE_DIR}/view/web)
set(DDM_THREE ${DDM_VIEWER_NODE_MODULES}/three)
set(DDM_VIEWER_DIR ${CMAKE_CURRENT_BINARY_DIR}/viewer)
set(viewer_files)
foreach(pair "${DDM_WEB_SRC}/index.html|index.html" "${DDM_WEB_SRC}/viewer.js|viewer.js"
             "${DDM_THREE}/build/three.module.js|three.module.js"
             "${DDM_THREE}/examples/jsm/controls/OrbitControls.js|OrbitControls.js")
  string(REPLACE "|" ";" parts "${pair}")
  list(GET parts 0 from)
  list(GET parts 1 to)
  if(NOT EXISTS ${from})
    message(WARNING "${from} is missing: `ddm view` will not work until deploy/install-deps.sh "
                    "has installed three.js (npm) and cmake runs again")
    continue()
  endif()
  add_custom_command(OUTPUT ${DDM_VIEWER_DIR}/${to}
                     COMMAND ${CMAKE_COMMAND} -E copy ${from} ${DDM_VIEWER_DIR}/${to}
                     DEPENDS ${from})
  list(APPEND viewer_files ${DDM_VIEWER_DIR}/${to})
endforeach()
add_custom_target(ddm_viewer_files ALL DEPENDS ${viewer_files})
add_dependencies(ddm ddm_viewer_files)
target_compile_options(ddm PRIVATE -Wall -Wextra -Wno-unused-parameter)

# The Python package (client/python) generates its own stubs as pip builds it.
