# ddm::engine: the Delaunay deformable model. CGAL is used only inside src/ (compile firewall);
# the public headers in include/ are plain value types. ddm::volume (volume/) is the ITK side.
add_subdirectory(volume)
add_subdirectory(mesh_io)
# CGAL as the engine's sources see it: every translation unit that includes engine/src's CGAL
# types must agree on CGAL_LINKED_WITH_TBB (it changes the triangulation's type).
add_library(ddm_engine_cgal INTERFACE)
target_link_libraries(ddm_engine_cgal INTERFACE CGAL::CGAL)
if(DDM_USE_TBB)
  target_compile_definitions(ddm_engine_cgal INTERFACE CGAL_LINKED_WITH_TBB NOMINMAX
                                                       DDM_HAVE_TBB)
  target_link_libraries(ddm_engine_cgal INTERFACE TBB::tbb TBB::tbbmalloc)
endif()

add_library(ddm_engine
  src/deformable_model.cc
  src/image_forces.cc
  src/intensity_model.cc
  src/mesh_decimation.cc
  src/metrics.cc
  src/moved_domain.cc
  src/resampler.cc
  src/seeding.cc
  src/seed_growth.cc
  src/segmentation.cc
  src/sizing_field.cc
  src/velocity_fields.cc
)
add_library(ddm::engine ALIAS ddm_engine)
target_include_directories(ddm_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                      PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(ddm_engine
  PUBLIC ddm::volume absl::status absl::statusor absl::strings
  PRIVATE ddm_engine_cgal absl::flat_hash_map Threads::Threads)
target_compile_options(ddm_engine PRIVATE -Wall -Wextra -Wno-unused-parameter)

# The engine demo: evolves a sample under an analytic field and writes a ParaView series.
add_executable(ddm_engine_demo tools/engine_demo.cc)
target_link_libraries(ddm_engine_demo PRIVATE ddm::engine ddm::mesh_io absl::flags absl::flags_parse)
