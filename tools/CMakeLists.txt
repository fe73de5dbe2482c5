# tools/: the panconvert binary (a table of CLI11 subcommands) and, in
# bench/, the benchmark program that `panconvert bench` runs.

# What every command shares (validators, help examples, progress and
# interrupts, typo detection); also linked by tests/shard_pipeline_tool.
add_library(panconvert_cli STATIC
  commands.h commands.cc
  command_line.h command_line.cc
  interrupt.h interrupt.cc
  progress.h progress.cc
  unknown_words.h unknown_words.cc
)
target_compile_options(panconvert_cli PRIVATE ${PANCONVERT_WARNING_FLAGS})
panconvert_use_pch(panconvert_cli)
target_include_directories(panconvert_cli PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panconvert_cli PUBLIC panconvert_core panconvert_formats CLI11::CLI11
                                            nlohmann_json::nlohmann_json)
add_executable(panconvert
  main.cc
  allocator.h allocator.cc
  demo_command.cc
  info_command.cc
  list_command.cc
  shard_commands.cc
  validate_command.cc
  synth_command.cc
  dataset_commands.cc
  pairs_command.cc
  build_command.cc
  infer_command.cc
  bench_command.cc
)
target_compile_options(panconvert PRIVATE ${PANCONVERT_WARNING_FLAGS})
panconvert_use_pch(panconvert)
target_link_libraries(panconvert PRIVATE panconvert_cli panconvert_corpus panconvert_evaluate opencv_imgcodecs CLI11::CLI11
                                         nlohmann_json::nlohmann_json)
target_compile_definitions(panconvert PRIVATE PANCONVERT_VERSION="${PROJECT_VERSION}")

if(PANCONVERT_TESTS)
  panconvert_add_test(allocator_test SRCS allocator_test.cc allocator.cc)
  panconvert_add_test(progress_test SRCS progress_test.cc LINK_LIBS panconvert_cli)
  panconvert_add_test(unknown_words_test SRCS unknown_words_test.cc
                      LINK_LIBS panconvert_cli)
endif()

add_subdirectory(bench)
