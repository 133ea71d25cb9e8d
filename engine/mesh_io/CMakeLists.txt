# ddm::mesh_io: interface-mesh writers (VTP/PVD, STL, PLY, OBJ) on the engine's plain mesh type;
# no CGAL, so the client links it too.
add_library(ddm_mesh_io src/mesh_writers.cc src/paraview_files.cc src/vtk_xml_arrays.cc)
add_library(ddm::mesh_io ALIAS ddm_mesh_io)
target_include_directories(ddm_mesh_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                              ${CMAKE_CURRENT_SOURCE_DIR}/../include)
target_link_libraries(ddm_mesh_io PUBLIC ddm::volume absl::status absl::statusor absl::strings
                                   PRIVATE PkgConfig::LIBDEFLATE PkgConfig::LIBLZMA)
target_compile_options(ddm_mesh_io PRIVATE -Wall -Wextra)
