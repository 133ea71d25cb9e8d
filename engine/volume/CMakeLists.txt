# ddm::volume: images with their physical frame and ITK-based IO (no CGAL), shared by the engine
# and the client.
add_library(ddm_volume src/filters.cc src/format_check.cc src/head_phantom.cc src/image.cc src/nifti_voxels.cc src/overlay.cc src/phantoms.cc
                       src/volume_io.cc)
add_library(ddm::volume ALIAS ddm_volume)
target_include_directories(ddm_volume PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(ddm_volume SYSTEM PRIVATE ${ITK_INCLUDE_DIRS})
target_link_libraries(ddm_volume PUBLIC absl::status absl::statusor absl::strings
                                 PRIVATE ${ITK_LIBRARIES} ZLIB::ZLIB PkgConfig::LIBDEFLATE)
target_compile_options(ddm_volume PRIVATE -Wall -Wextra -Wno-unused-parameter)
