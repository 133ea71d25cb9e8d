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

# The same file IO without DICOM (GDCM: its dictionaries take 20 ms to load in every process that
# links it), for ddm-decode, which reads single uploaded files only.
add_library(ddm_volume_files src/format_check.cc src/image.cc src/nifti_voxels.cc src/volume_io.cc)
target_include_directories(ddm_volume_files PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(ddm_volume_files SYSTEM PRIVATE ${ITK_INCLUDE_DIRS})
target_compile_definitions(ddm_volume_files PRIVATE DDM_VOLUME_FILES_ONLY)
target_link_libraries(ddm_volume_files PUBLIC absl::status absl::statusor absl::strings
                                       PRIVATE ITKIONIFTI ITKIONRRD ITKIOMeta ITKIOImageBase
                                               ITKCommon ZLIB::ZLIB PkgConfig::LIBDEFLATE)
target_compile_options(ddm_volume_files PRIVATE -Wall -Wextra -Wno-unused-parameter)
