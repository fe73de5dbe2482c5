# tools/: the panconvert binary (a table of CLI11 subcommands) and benchmarks.
add_executable(panconvert
  main.cc
  commands.h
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
  progress.h progress.cc
)
target_compile_options(panconvert PRIVATE ${PANCONVERT_WARNING_FLAGS})
target_link_libraries(panconvert PRIVATE panconvert_converters opencv_imgcodecs CLI11::CLI11
                                         nlohmann_json::nlohmann_json)
target_compile_definitions(panconvert PRIVATE PANCONVERT_VERSION="${PROJECT_VERSION}")

if(PANCONVERT_BENCHMARKS)
  add_subdirectory(bench)
endif()
