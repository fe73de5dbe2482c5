# Helpers in the manner of COLMAP's CMakeHelper.cmake: one library per layer, one
# test target per *_test.cc file, ctest names "<folder>/<name>".

set(PANCONVERT_WARNING_FLAGS -Wall -Wextra -Wpedantic)
if(PANCONVERT_WERROR)
  list(APPEND PANCONVERT_WARNING_FLAGS -Werror)
endif()

# panconvert_add_library(NAME SRCS ... PUBLIC_LINK_LIBS ... PRIVATE_LINK_LIBS ...)
function(panconvert_add_library NAME)
  cmake_parse_arguments(ARG "" "" "SRCS;PUBLIC_LINK_LIBS;PRIVATE_LINK_LIBS" ${ARGN})
  add_library(${NAME} STATIC ${ARG_SRCS})
  target_compile_options(${NAME} PRIVATE ${PANCONVERT_WARNING_FLAGS})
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
  target_compile_options(${TARGET} PRIVATE ${PANCONVERT_WARNING_FLAGS})
  target_link_libraries(${TARGET} PRIVATE ${ARG_LINK_LIBS} panconvert_gtest_main GTest::gtest
                                          GTest::gmock)
  add_test(NAME ${FOLDER}/${NAME} COMMAND ${TARGET})
  set_tests_properties(${FOLDER}/${NAME} PROPERTIES
    ENVIRONMENT "PANCONVERT_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  if(ARG_LABELS)
    set_tests_properties(${FOLDER}/${NAME} PROPERTIES LABELS "${ARG_LABELS}")
  endif()
endfunction()
