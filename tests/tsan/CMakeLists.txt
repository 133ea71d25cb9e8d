# ThreadSanitizer build only (DDM_SANITIZER=tsan): the absl::Mutex annotations, as a shared library
# that every executable links first so that its definitions interpose libabsl_synchronization's.
add_library(ddm_tsan_annotations SHARED absl_mutex_annotations.cc)
target_link_libraries(ddm_tsan_annotations PRIVATE absl::synchronization ${CMAKE_DL_LIBS})
