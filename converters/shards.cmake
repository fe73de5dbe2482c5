# The shard conversion driver (DESIGN.md §3, docs/shards.md). Included from
# converters/CMakeLists.txt.
target_sources(panconvert_converters PRIVATE
  shard_pipeline.h shard_pipeline.cc
  output_folder.h output_folder.cc
)
set_source_files_properties(shard_pipeline.cc PROPERTIES
  COMPILE_DEFINITIONS "PANCONVERT_VERSION=\"${PROJECT_VERSION}\"")

if(PANCONVERT_TESTS)
  panconvert_add_test(shard_pipeline_test SRCS shard_pipeline_test.cc
                      LINK_LIBS panconvert_converters)
  panconvert_add_test(output_folder_test SRCS output_folder_test.cc
                      LINK_LIBS panconvert_converters)
endif()
