# ddm::client: the stub wrapper library; cli/: the `ddm` command-line client. No CGAL: the client
# needs the wire (ddm::proto), images (ddm::volume) and mesh writers (ddm::mesh_io) only.
add_library(ddm_client src/client.cc src/digest_cache.cc)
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
add_executable(ddm cli/main.cc)
target_link_libraries(ddm PRIVATE ddm_cli absl::flags)
target_compile_options(ddm PRIVATE -Wall -Wextra -Wno-unused-parameter)

# The Python package (client/python) generates its own stubs as pip builds it.
