# core/: pure math and data types. No file I/O, no logging, no CLI.
panconvert_add_library(panconvert_core
  SRCS
    augment.h augment.cc
    camera.h camera.cc
    convention_check.h convention_check.cc
    check.h check.cc
    depth_flow.h depth_flow.cc
    depth_flow_levels.h
    depth_flow_rows.h depth_flow_rows.cc
    disparity.h disparity.cc
    disparity_levels.h
    float_image.h float_image.cc
    flow_color.h flow_color.cc
    metrics.h metrics.cc
    photometric.h photometric.cc
    progress.h progress.cc
    pair_selection.h pair_selection.cc
    pose.h pose.cc
    random.h random.cc
    relative_pose.h relative_pose.cc
    sha256.h sha256.cc
    sparse_matches.h sparse_matches.cc
    text.h text.cc
    types.h
    warp.h warp.cc
  PUBLIC_LINK_LIBS
    Eigen3::Eigen opencv_core opencv_imgproc opencv_calib3d TBB::tbb
  PRIVATE_LINK_LIBS
    OpenSSL::Crypto
)

# -fno-math-errno (the ray-distance kernels' std::sqrt loops vectorise) is
# set for the whole project in the top-level CMakeLists.txt: one precompiled
# header serves every target, and Clang refuses it across that option.
# depth_flow_rows.cc's vector and scalar kernels must round identically, and
# so must the per-row coefficients depth_flow.cc computes for them: no fused
# multiply-adds (also not under -march=native or Clang's default contraction).
set_source_files_properties(depth_flow.cc depth_flow_rows.cc PROPERTIES
                            COMPILE_OPTIONS -ffp-contract=off)

if(PANCONVERT_TESTS)
  foreach(name augment camera depth_flow disparity flow_color metrics pair_selection pose progress random relative_pose sha256
               sparse_matches text warp)
    panconvert_add_test(${name}_test SRCS ${name}_test.cc LINK_LIBS panconvert_core)
  endforeach()
  # Validation by warping (docs/validation.md).
  foreach(name photometric convention_check)
    panconvert_add_test(${name}_test SRCS ${name}_test.cc LINK_LIBS panconvert_core)
  endforeach()
endif()
