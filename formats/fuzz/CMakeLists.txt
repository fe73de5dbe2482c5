# libFuzzer harnesses, one per parser (docs/fuzzing.md). Built only with
# -DPANCONVERT_FUZZERS=ON and clang; they link panconvert_formats_fuzz, the
# formats sources compiled again with coverage instrumentation.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "PANCONVERT_FUZZERS needs clang (libFuzzer)")
endif()

panconvert_add_fuzz_library(panconvert_formats)

set(PANCONVERT_FUZZ_SECONDS 5 CACHE STRING "Seconds per harness in the ctest fuzz smoke run")

foreach(name camera_text colmap_model cvo_legacy exr flo hdf5 hypersim_csv image json_metadata npy
             pfm png16 sintel tar)
  panconvert_add_fuzzer(${name} panconvert_formats)
endforeach()

# Parsers that live in converters/: the harness compiles the parser's own
# source with coverage instrumentation and takes everything else (registry,
# other readers) from panconvert_converters. The archive's copy of that
# source is then never pulled in: the harness object already defines all of
# its symbols.
set(_converter_fuzzers
    dynamic_replica=readers/dynamic_replica)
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
find_package(ZLIB REQUIRED)
target_link_libraries(panconvert_dynamic_replica_fuzzer PRIVATE ZLIB::ZLIB)
