# Reference inference (issue 10, docs/inference.md): matchers and the unified
# post-processing. Included from core/CMakeLists.txt.
target_sources(panconvert_core PRIVATE
  matcher.h matcher.cc
  relative_pose.h relative_pose.cc
  sparse_matches.h sparse_matches.cc
)
target_link_libraries(panconvert_core PUBLIC opencv_video opencv_calib3d opencv_dnn)

if(PANCONVERT_TESTS)
  foreach(name matcher relative_pose sparse_matches)
    panconvert_add_test(${name}_test SRCS ${name}_test.cc LINK_LIBS panconvert_core)
  endforeach()
endif()
