# tools/: the panconvert binary (a table of CLI11 subcommands) and benchmarks.

# The measurements behind `panconvert bench` (docs/benchmarks.md): kernels vs
# numpy, conversions vs the I/O floor, peak memory.
add_library(panconvert_bench STATIC
  bench/bench_scene.h bench/bench_scene.cc
  bench/kernel_bench.h bench/kernel_bench.cc
  bench/pipeline_bench.h bench/pipeline_bench.cc
  bench/subprocess.h bench/subprocess.cc
)
target_compile_options(panconvert_bench PRIVATE ${PANCONVERT_WARNING_FLAGS})
panconvert_use_pch(panconvert_bench)
target_include_directories(panconvert_bench PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panconvert_bench PUBLIC panconvert_corpus panconvert_evaluate TBB::tbb
                                              nlohmann_json::nlohmann_json)
# What every command shares (validators, help examples, progress and
# interrupts, typo detection); also linked by tests/shard_pipeline_tool.
add_library(panconvert_cli STATIC
  commands.h commands.cc
  interrupt.h interrupt.cc
  progress.h progress.cc
  unknown_words.h unknown_words.cc
)
target_compile_options(panconvert_cli PRIVATE ${PANCONVERT_WARNING_FLAGS})
panconvert_use_pch(panconvert_cli)
target_include_directories(panconvert_cli PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panconvert_cli PUBLIC panconvert_core CLI11::CLI11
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
target_link_libraries(panconvert PRIVATE panconvert_cli panconvert_bench panconvert_corpus panconvert_evaluate opencv_imgcodecs CLI11::CLI11
                                         nlohmann_json::nlohmann_json)
target_compile_definitions(panconvert PRIVATE PANCONVERT_VERSION="${PROJECT_VERSION}"
                                              PANCONVERT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

if(PANCONVERT_TESTS)
  panconvert_add_test(allocator_test SRCS allocator_test.cc allocator.cc)
  panconvert_add_test(progress_test SRCS progress_test.cc LINK_LIBS panconvert_cli)
  panconvert_add_test(unknown_words_test SRCS unknown_words_test.cc
                      LINK_LIBS panconvert_cli)
endif()

if(PANCONVERT_BENCHMARKS)
  add_subdirectory(bench)
endif()

# `panconvert bench --quick`: the numpy references compute what the kernels
# compute (agreement within the documented tolerances) and the command runs
# end to end; timings at these sizes mean nothing and are not checked.
find_program(PANCONVERT_SYSTEM_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(PANCONVERT_TESTS AND PANCONVERT_SYSTEM_PYTHON)
  add_test(NAME cli/bench_quick
           COMMAND panconvert bench --quick --only kernels --json
                   --python ${PANCONVERT_SYSTEM_PYTHON}
                   --work-dir ${CMAKE_CURRENT_BINARY_DIR}/bench_quick)
  set_tests_properties(cli/bench_quick PROPERTIES
    PASS_REGULAR_EXPRESSION "\"agrees\": true"
    FAIL_REGULAR_EXPRESSION "\"agrees\": false;numpy did not run")
endif()
# The end-to-end part at toy sizes: synth, conversions on 1 thread and on
# every core against one floor, the JSON report (timings not checked).
if(PANCONVERT_TESTS)
  add_test(NAME cli/bench_quick_e2e
           COMMAND panconvert bench --quick --only e2e --json
                   --work-dir ${CMAKE_CURRENT_BINARY_DIR}/bench_quick_e2e)
  set_tests_properties(cli/bench_quick_e2e PROPERTIES
    PASS_REGULAR_EXPRESSION "\"bar\": true,[^}]*\"net_ratio_convert_over_floor\"")
endif()
add_test(NAME cli/help_bench COMMAND panconvert bench --help)
set_tests_properties(cli/help_bench PROPERTIES PASS_REGULAR_EXPRESSION "Usage")
