# evaluate/: validation of converted samples by warping, sample panels, and
# reference inference (classical and ONNX matchers, metrics per dataset).
panconvert_add_library(panconvert_evaluate
  SRCS
    validation.h validation.cc
    panel.h panel.cc
    matcher.h matcher.cc
    inference.h inference.cc
    report_fields.h report_fields.cc
  PUBLIC_LINK_LIBS
    panconvert_pipeline panconvert_formats panconvert_core
    opencv_video opencv_calib3d opencv_dnn
)

if(PANCONVERT_TESTS)
  foreach(name validation panel matcher inference report_fields)
    panconvert_add_test(${name}_test SRCS ${name}_test.cc
                        LINK_LIBS panconvert_evaluate panconvert_readers)
  endforeach()
endif()
