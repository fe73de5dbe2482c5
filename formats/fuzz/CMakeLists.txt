# libFuzzer harnesses, one per parser (docs/fuzzing.md). Built only with
# -DPANCONVERT_FUZZERS=ON and clang. The formats sources are compiled a second
# time into panconvert_formats_fuzz with coverage instrumentation
# (-fsanitize=fuzzer-no-link) so the regular library stays uninstrumented.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "PANCONVERT_FUZZERS needs clang (libFuzzer)")
endif()

get_target_property(_formats_sources panconvert_formats SOURCES)
set(_fuzz_sources "")
foreach(_source ${_formats_sources})
  if(IS_ABSOLUTE "${_source}")
    list(APPEND _fuzz_sources "${_source}")
  else()
    list(APPEND _fuzz_sources "${PROJECT_SOURCE_DIR}/formats/${_source}")
  endif()
endforeach()
add_library(panconvert_formats_fuzz STATIC ${_fuzz_sources})
target_compile_options(panconvert_formats_fuzz PRIVATE -fsanitize=fuzzer-no-link)
if(PANCONVERT_PCH)
  # Its own precompiled header: the coverage flag differs from the libraries'.
  target_precompile_headers(panconvert_formats_fuzz PRIVATE ${PANCONVERT_PCH_HEADERS})
endif()
target_include_directories(panconvert_formats_fuzz PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panconvert_formats_fuzz
  PUBLIC panconvert_core opencv_core opencv_imgcodecs nlohmann_json::nlohmann_json
  PRIVATE hdf5::hdf5 OpenEXR::OpenEXR ZLIB::ZLIB PkgConfig::LIBDEFLATE TBB::tbb)

set(PANCONVERT_FUZZ_SECONDS 5 CACHE STRING "Seconds per harness in the ctest fuzz smoke run")

foreach(name camera_text colmap_model dynamic_replica exr flo hdf5 hypersim_csv image json_metadata npy pfm png16 sintel tar)
  set(target panconvert_${name}_fuzzer)
  add_executable(${target} ${name}_fuzzer.cc)
  target_compile_options(${target} PRIVATE ${PANCONVERT_WARNING_FLAGS} -fsanitize=fuzzer)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${target} PRIVATE panconvert_formats_fuzz)
  add_test(NAME fuzz/${name}
           COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzzer.sh $<TARGET_FILE:${target}>
                   ${name} ${PANCONVERT_FUZZ_SECONDS} ${PROJECT_SOURCE_DIR}
                   ${CMAKE_CURRENT_BINARY_DIR}/corpus/${name})
  set_tests_properties(fuzz/${name} PROPERTIES LABELS fuzz TIMEOUT 120)
endforeach()

# Parsers that live in converters/: the harness compiles the parser's own
# source with coverage instrumentation and takes everything else (registry,
# other readers) from panconvert_converters. The archive's copy of that
# source is then never pulled in: the harness object already defines all of
# its symbols.
set(_converter_fuzzers
    cvo_legacy=readers/cvo
    recipe=corpus/recipe)
foreach(pair ${_converter_fuzzers})
  string(REPLACE "=" ";" pair "${pair}")
  list(GET pair 0 name)
  list(GET pair 1 source)
  set(target panconvert_${name}_fuzzer)
  add_executable(${target} ${name}_fuzzer.cc
                           ${PROJECT_SOURCE_DIR}/${source}.cc)
  target_compile_options(${target} PRIVATE ${PANCONVERT_WARNING_FLAGS} -fsanitize=fuzzer)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${target} PRIVATE
    PANCONVERT_CONVERTER_VERSION="panconvert ${PROJECT_VERSION}")
  target_link_libraries(${target} PRIVATE panconvert_corpus)
  add_test(NAME fuzz/${name}
           COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzzer.sh $<TARGET_FILE:${target}>
                   ${name} ${PANCONVERT_FUZZ_SECONDS} ${PROJECT_SOURCE_DIR}
                   ${CMAKE_CURRENT_BINARY_DIR}/corpus/${name})
  set_tests_properties(fuzz/${name} PROPERTIES LABELS fuzz TIMEOUT 120)
endforeach()
