# Reference inference on shards: metrics per dataset and task, predictions as
# shards (issue 10, docs/inference.md). Included from converters/CMakeLists.txt.
target_sources(panconvert_converters PRIVATE
  inference.h inference.cc
)

if(PANCONVERT_TESTS)
  panconvert_add_test(inference_test SRCS inference_test.cc
                      LINK_LIBS panconvert_converters)
endif()
