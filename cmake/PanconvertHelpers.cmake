# Helpers in the manner of COLMAP's CMakeHelper.cmake: one library per layer, one
# test target per *_test.cc file, ctest names "<folder>/<name>".

set(PANCONVERT_WARNING_FLAGS -Wall -Wextra -Wpedantic)
if(PANCONVERT_WERROR)
  list(APPEND PANCONVERT_WARNING_FLAGS -Werror)
endif()

# Precompiled headers. Nearly every file includes OpenCV's core, Eigen and
# (through the sample and registry headers) nlohmann/json (4 - 6 s each with
# -fsyntax-only); as code generation dominates at -O3 and under the
# sanitizers, the saving is 10 - 15 % per file (docs/ci.md). One header set for the
# libraries and tools, one with GoogleTest added for the tests, each compiled
# once and reused by every target (REUSE_FROM: the targets share the warning
# flags and language level). A file whose options make the compiler refuse
# the precompiled header fails the build (-Winvalid-pch with -Werror) instead
# of silently parsing everything again.
option(PANCONVERT_PCH "Precompile the heavy third-party headers" ON)
set(PANCONVERT_PCH_HEADERS
  <algorithm> <array> <cstdint> <filesystem> <functional> <map> <memory> <optional>
  <stdexcept> <string> <string_view> <utility> <vector>
  <Eigen/Core> <Eigen/Geometry> <opencv2/core.hpp> <nlohmann/json.hpp>)
# The packages those headers come from (their include paths).
set(PANCONVERT_PCH_LINK_LIBS Eigen3::Eigen opencv_core nlohmann_json::nlohmann_json)

# Test code (not the libraries it tests) is compiled at -O1 in Release
# builds: a test file took 17 s at -O3 and 13 s at -O1, and the tests' own
# loops are not what they measure. Other build types keep their flags.
set(PANCONVERT_TEST_OPT_FLAGS "")
if(CMAKE_BUILD_TYPE STREQUAL "Release")
  set(PANCONVERT_TEST_OPT_FLAGS -O1)
endif()

# panconvert_pch_target(NAME HEADERS ... LINK_LIBS ... [OPTIONS ...]): the
# target whose precompiled header the others reuse.
function(panconvert_pch_target NAME)
  cmake_parse_arguments(ARG "" "" "HEADERS;LINK_LIBS;OPTIONS" ${ARGN})
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/${NAME}.cc "// the precompiled header's own translation unit\n")
  add_library(${NAME} OBJECT ${CMAKE_CURRENT_BINARY_DIR}/${NAME}.cc)
  target_compile_options(${NAME} PRIVATE ${PANCONVERT_WARNING_FLAGS} ${ARG_OPTIONS})
  target_link_libraries(${NAME} PUBLIC ${ARG_LINK_LIBS})
  target_precompile_headers(${NAME} PRIVATE ${ARG_HEADERS})
endfunction()

# Called once from the top level, after the packages and global compile
# options.
function(panconvert_add_pch_targets)
  if(NOT PANCONVERT_PCH)
    return()
  endif()
  panconvert_pch_target(panconvert_pch HEADERS ${PANCONVERT_PCH_HEADERS}
    LINK_LIBS ${PANCONVERT_PCH_LINK_LIBS})
  if(PANCONVERT_TESTS)
    panconvert_pch_target(panconvert_test_pch
      HEADERS ${PANCONVERT_PCH_HEADERS} <gtest/gtest.h> <gmock/gmock.h>
      LINK_LIBS ${PANCONVERT_PCH_LINK_LIBS} GTest::gtest GTest::gmock
      OPTIONS ${PANCONVERT_TEST_OPT_FLAGS})
  endif()
endfunction()

# panconvert_use_pch(TARGET [TEST]): reuse the libraries' (or the tests')
# precompiled header.
function(panconvert_use_pch TARGET)
  if(NOT PANCONVERT_PCH)
    return()
  endif()
  set(pch panconvert_pch)
  if(ARGV1 STREQUAL "TEST")
    set(pch panconvert_test_pch)
  endif()
  # The precompiled header's include paths, for the compilers that need them
  # to check it.
  target_link_libraries(${TARGET} PRIVATE ${PANCONVERT_PCH_LINK_LIBS})
  target_precompile_headers(${TARGET} REUSE_FROM ${pch})
endfunction()

# panconvert_add_library(NAME SRCS ... PUBLIC_LINK_LIBS ... PRIVATE_LINK_LIBS ...)
function(panconvert_add_library NAME)
  cmake_parse_arguments(ARG "" "" "SRCS;PUBLIC_LINK_LIBS;PRIVATE_LINK_LIBS" ${ARGN})
  add_library(${NAME} STATIC ${ARG_SRCS})
  target_compile_options(${NAME} PRIVATE ${PANCONVERT_WARNING_FLAGS})
  panconvert_use_pch(${NAME})
  target_include_directories(${NAME} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${NAME} PUBLIC ${ARG_PUBLIC_LINK_LIBS} PRIVATE ${ARG_PRIVATE_LINK_LIBS})
endfunction()

# panconvert_add_test(NAME SRCS ... LINK_LIBS ... [LABELS ...])
# Target panconvert_<folder>_<name>, ctest "<folder>/<name>".
function(panconvert_add_test NAME)
  cmake_parse_arguments(ARG "" "" "SRCS;LINK_LIBS;LABELS" ${ARGN})
  get_filename_component(FOLDER ${CMAKE_CURRENT_SOURCE_DIR} NAME)
  set(TARGET panconvert_${FOLDER}_${NAME})
  add_executable(${TARGET} ${ARG_SRCS})
  target_compile_options(${TARGET} PRIVATE ${PANCONVERT_WARNING_FLAGS} ${PANCONVERT_TEST_OPT_FLAGS})
  target_link_libraries(${TARGET} PRIVATE ${ARG_LINK_LIBS} panconvert_gtest_main GTest::gtest
                                          GTest::gmock)
  panconvert_use_pch(${TARGET} TEST)
  add_test(NAME ${FOLDER}/${NAME} COMMAND ${TARGET})
  set_tests_properties(${FOLDER}/${NAME} PROPERTIES
    ENVIRONMENT "PANCONVERT_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  if(ARG_LABELS)
    set_tests_properties(${FOLDER}/${NAME} PROPERTIES LABELS "${ARG_LABELS}")
  endif()
endfunction()

# panconvert_add_fuzz_library(LIB): LIB's own sources compiled a second time
# with coverage instrumentation (-fsanitize=fuzzer-no-link) into LIB_fuzz, so
# the harnesses beside LIB's sources see coverage there while the regular
# library stays uninstrumented; LIB's dependencies are linked as they are.
function(panconvert_add_fuzz_library LIB)
  get_target_property(sources ${LIB} SOURCES)
  get_target_property(dir ${LIB} SOURCE_DIR)
  set(paths "")
  foreach(source ${sources})
    if(IS_ABSOLUTE "${source}")
      list(APPEND paths "${source}")
    else()
      list(APPEND paths "${dir}/${source}")
    endif()
  endforeach()
  add_library(${LIB}_fuzz STATIC ${paths})
  target_compile_options(${LIB}_fuzz PRIVATE -fsanitize=fuzzer-no-link)
  get_target_property(definitions ${LIB} COMPILE_DEFINITIONS)
  if(definitions)
    target_compile_definitions(${LIB}_fuzz PRIVATE ${definitions})
  endif()
  get_target_property(includes ${LIB} INCLUDE_DIRECTORIES)
  target_include_directories(${LIB}_fuzz PRIVATE ${includes})
  if(PANCONVERT_PCH)
    # Its own precompiled header: the coverage flag differs from the libraries'.
    target_precompile_headers(${LIB}_fuzz PRIVATE ${PANCONVERT_PCH_HEADERS})
  endif()
  target_include_directories(${LIB}_fuzz PUBLIC ${PROJECT_SOURCE_DIR})
  get_target_property(libs ${LIB} LINK_LIBRARIES)
  target_link_libraries(${LIB}_fuzz PUBLIC ${libs})
endfunction()

# panconvert_add_fuzzer(NAME LIB): the harness NAME_fuzzer.cc of the current
# folder linked with LIB_fuzz; ctest fuzz/NAME runs it for
# PANCONVERT_FUZZ_SECONDS on the committed seeds of corpus/NAME beside it
# (formats/fuzz/run_fuzzer.sh, docs/fuzzing.md).
function(panconvert_add_fuzzer NAME LIB)
  set(target panconvert_${NAME}_fuzzer)
  add_executable(${target} ${NAME}_fuzzer.cc)
  target_compile_options(${target} PRIVATE ${PANCONVERT_WARNING_FLAGS} -fsanitize=fuzzer)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${target} PRIVATE ${LIB}_fuzz)
  add_test(NAME fuzz/${NAME}
           COMMAND sh ${PROJECT_SOURCE_DIR}/formats/fuzz/run_fuzzer.sh $<TARGET_FILE:${target}>
                   ${NAME} ${PANCONVERT_FUZZ_SECONDS} ${PROJECT_SOURCE_DIR}
                   ${CMAKE_CURRENT_BINARY_DIR}/corpus/${NAME}
                   ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${NAME})
  set_tests_properties(fuzz/${NAME} PROPERTIES LABELS fuzz TIMEOUT 120)
endfunction()
