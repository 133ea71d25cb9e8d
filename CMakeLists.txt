# ddm: a remote segmentation service built on Delaunay Deformable Models.
cmake_minimum_required(VERSION 3.25)
# C is enabled because ITK's CMake config runs C try_compiles (HDF5).
project(ddm VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DDM_BUILD_TESTS "Build the tests" ON)
option(DDM_BUILD_BENCHMARKS "Build the benchmarks" ON)
# Set by the asan and tsan presets (CMakePresets.json), which also set the compiler flags.
set(DDM_SANITIZER "" CACHE STRING "Sanitizer build: empty, asan (ASan + UBSan) or tsan")

find_package(absl CONFIG REQUIRED)
# CGAL is header-only; keep its includes inside engine/src (a compile firewall).
find_package(CGAL CONFIG REQUIRED)
# TBB (libtbb-dev) for CGAL's parallel Delaunay construction. Off under ThreadSanitizer: Debian's
# TBB is not instrumented, so its task joins would look like races (that build uses CGAL's
# sequential triangulation; the engine's own threads are still checked).
if(DDM_SANITIZER STREQUAL "tsan")
  set(DDM_USE_TBB_DEFAULT OFF)
else()
  set(DDM_USE_TBB_DEFAULT ON)
endif()
option(DDM_USE_TBB "Build the Delaunay triangulation in parallel (TBB)" ${DDM_USE_TBB_DEFAULT})
if(DDM_USE_TBB)
  find_package(TBB CONFIG REQUIRED COMPONENTS tbb tbbmalloc)
endif()
# ITK for images (readers, writers, filters); its config needs the C language enabled.
find_package(ITK 5.2 REQUIRED COMPONENTS ITKCommon ITKIOImageBase ITKIONIFTI ITKIONRRD ITKIOMeta
                                         ITKIOGDCM ITKIOPNG ITKSmoothing ITKImageGradient
                                         ITKLevelSets)
# DCMTK (libdcmtk-dev) for the client's DICOM SEG output and DICOM series (client/cli/dicom_*).
find_package(DCMTK CONFIG REQUIRED)

# gRPC and Protobuf for the wire (server/, client/); OpenSSL for SHA-256 of payloads.
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(Threads REQUIRED)
# zlib: the upload checks inflate compressed payloads (bounded) before ITK reads them.
find_package(ZLIB REQUIRED)
# libdeflate: NIfTI voxels inflated in one pass, several times zlib's speed (Debian's libdeflate-dev).
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBDEFLATE REQUIRED IMPORTED_TARGET libdeflate)
# liblzma: VTK files' arrays compressed as VTK's vtkLZMADataCompressor reads them (liblzma-dev).
pkg_check_modules(LIBLZMA REQUIRED IMPORTED_TARGET liblzma)
# The live viewer's local web server (client/view), and its test's HTTP client.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

if(DDM_SANITIZER STREQUAL "tsan")
  # Makes Debian's (uninstrumented) absl::Mutex visible to ThreadSanitizer in every executable.
  add_subdirectory(tests/tsan)
  link_libraries(ddm_tsan_annotations)
endif()

add_subdirectory(engine)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(client)

if(DDM_BUILD_TESTS)
  enable_testing()
  find_package(GTest CONFIG REQUIRED)
  add_subdirectory(tests)
endif()
