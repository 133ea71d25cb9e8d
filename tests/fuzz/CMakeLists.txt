# Fuzz targets (LLVMFuzzerTestOneInput) for everything that parses bytes from outside: each
# upload format's decoding, the decoder's output, request validation, checkpoint loading and the
# client's seeds. With the fuzz preset (clang, DDM_LIBFUZZER) they are libFuzzer binaries
# (tests/fuzz/run_fuzzers.sh runs them); in every other build they replay their seed corpus
# (corpus/<name>/, written by ddm_fuzz_make_corpus) as ctest cases.
set(DDM_LIBFUZZER OFF CACHE BOOL "Link the fuzz targets with libFuzzer (clang; the fuzz preset)")

add_custom_target(ddm_fuzzers)

function(ddm_fuzzer name source)
  add_executable(fuzz_${name} ${source})
  target_link_libraries(fuzz_${name} PRIVATE ${ARGN})
  target_include_directories(fuzz_${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  add_dependencies(ddm_fuzzers fuzz_${name})
  if(DDM_LIBFUZZER)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  else()
    target_sources(fuzz_${name} PRIVATE replay_main.cc)
    add_test(NAME fuzz_corpus_${name}
             COMMAND fuzz_${name} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
    set_tests_properties(fuzz_corpus_${name} PROPERTIES TIMEOUT ${DDM_TEST_TIMEOUT})
  endif()
endfunction()

foreach(format nifti nrrd metaimage)
  if(format STREQUAL "nifti")
    set(enum kNifti)
  elseif(format STREQUAL "nrrd")
    set(enum kNrrd)
  else()
    set(enum kMetaImage)
  endif()
  ddm_fuzzer(upload_${format} fuzz_upload.cc ddm_decoded_volume)
  target_compile_definitions(fuzz_upload_${format} PRIVATE DDM_FUZZ_FORMAT=${enum})
endforeach()
ddm_fuzzer(decoded_volume fuzz_decoded_volume.cc ddm_decoded_volume)
ddm_fuzzer(create_session_request fuzz_create_session_request.cc ddm::server_core)
ddm_fuzzer(checkpoint fuzz_checkpoint.cc ddm::server_core)
ddm_fuzzer(seeds fuzz_seeds.cc ddm_cli)

if(NOT DDM_LIBFUZZER)
  add_executable(ddm_fuzz_make_corpus make_corpus.cc)
  target_link_libraries(ddm_fuzz_make_corpus PRIVATE ddm::server_core ddm_decoded_volume)
  target_include_directories(ddm_fuzz_make_corpus PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endif()
