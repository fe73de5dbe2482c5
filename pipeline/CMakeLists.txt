# pipeline/: the shard conversion driver (DESIGN.md §3, docs/shards.md): a
# SampleSource of planned samples in, verified shards, index and rejects out;
# the output folder's ownership rules and the task vocabulary.
panconvert_add_library(panconvert_pipeline
  SRCS
    task.h task.cc
    shard_pipeline.h shard_pipeline.cc
    pipeline_run.h
    shard_plan.h shard_plan.cc
    earlier_output.h earlier_output.cc
    shard_writer.h shard_writer.cc
    shard_index.h shard_index.cc
    folder_files.h folder_files.cc
    output_folder.h output_folder.cc
    decoded_map_cache.h decoded_map_cache.cc
  PUBLIC_LINK_LIBS
    panconvert_formats panconvert_core
)
set_source_files_properties(shard_pipeline.cc PROPERTIES
  COMPILE_DEFINITIONS "PANCONVERT_VERSION=\"${PROJECT_VERSION}\"")

if(PANCONVERT_TESTS)
  foreach(name shard_pipeline output_folder decoded_map_cache earlier_output
      folder_files)
    panconvert_add_test(${name}_test SRCS ${name}_test.cc LINK_LIBS panconvert_pipeline)
  endforeach()
endif()
