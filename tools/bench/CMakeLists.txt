# The benchmark program panconvert_bench (run by `panconvert bench`, or
# directly): kernels vs numpy, conversions vs the I/O floor and vs the
# torchvision peer, peak memory (docs/benchmarks.md). Its own target, so that
# the panconvert binary carries none of it.
add_library(panconvert_bench_parts STATIC
  bench_scene.h bench_scene.cc
  kernel_bench.h kernel_bench.cc
  peer_bench.h peer_bench.cc
  pipeline_bench.h pipeline_bench.cc
  subprocess.h subprocess.cc
)
target_compile_options(panconvert_bench_parts PRIVATE ${PANCONVERT_WARNING_FLAGS})
panconvert_use_pch(panconvert_bench_parts)
target_include_directories(panconvert_bench_parts PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panconvert_bench_parts PUBLIC panconvert_corpus panconvert_evaluate
                                                    TBB::tbb nlohmann_json::nlohmann_json)
add_executable(panconvert_bench bench_main.cc ../allocator.h ../allocator.cc)
target_compile_options(panconvert_bench PRIVATE ${PANCONVERT_WARNING_FLAGS})
target_link_libraries(panconvert_bench PRIVATE panconvert_bench_parts panconvert_cli)
# The Python module's build folder for the python_module case ("" = none).
set(panconvert_bench_python_dir "")
if(PANCONVERT_PYTHON)
  set(panconvert_bench_python_dir "${PROJECT_BINARY_DIR}/python")
endif()
target_compile_definitions(panconvert_bench PRIVATE
                           PANCONVERT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                           PANCONVERT_PYTHON_DIR="${panconvert_bench_python_dir}")
# Beside panconvert, which looks for it there; its Python scripts where it
# looks for them (PREFIX/share/panconvert/bench).
include(GNUInstallDirs)
install(TARGETS panconvert_bench OPTIONAL RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES kernels_numpy.py peer_torchvision.py python_module_bench.py
        DESTINATION ${CMAKE_INSTALL_DATADIR}/panconvert/bench)

if(PANCONVERT_TESTS)
  panconvert_add_test(peer_bench_test SRCS peer_bench_test.cc
                      LINK_LIBS panconvert_bench_parts)
  panconvert_add_test(pipeline_bench_test SRCS pipeline_bench_test.cc
                      LINK_LIBS panconvert_bench_parts)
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
    FAIL_REGULAR_EXPRESSION "\"agrees\": false;numpy did not run;\"bars\":")
endif()
# The end-to-end part at toy sizes: synth, conversions on 2 threads (the
# bar's) and on 1 thread against one floor, the torchvision peer, the JSON
# report with no bars (timings not checked).
if(PANCONVERT_TESTS)
  add_test(NAME cli/bench_quick_e2e
           COMMAND panconvert bench --quick --only e2e --json
                   --work-dir ${CMAKE_CURRENT_BINARY_DIR}/bench_quick_e2e)
  # The bar's case holds the CPU ratio (non-negative) and the wall ratios;
  # the peer's fields (non-negative where it ran) follow them.
  set_tests_properties(cli/bench_quick_e2e PROPERTIES
    PASS_REGULAR_EXPRESSION "\"bar\": true,[^}]*\"net_cpu_ratio_convert_over_floor\": [0-9][^}]*\"net_ratio_convert_over_floor\"[^}]*(\"ours_samples_per_cpu_s\": [0-9][^}]*\"peer_samples_per_cpu_s\": [0-9][^}]*\"ratio_ours_over_peer_per_cpu_s\": [0-9]|\"peer_skipped\")"
    FAIL_REGULAR_EXPRESSION "_per_cpu_s\": -;\"bars\":;\"all_bars_met\"")
  add_test(NAME cli/help_bench COMMAND panconvert bench --help)
  set_tests_properties(cli/help_bench PROPERTIES PASS_REGULAR_EXPRESSION "Usage")
endif()

# Benchmarks (Google Benchmark) and their numpy references.
#
# depth_flow_benchmark: DepthPoseToFlow with the occlusion test at 1024x768,
# 1 and 2 TBB threads. bench_geometry: runs it next to the float32 numpy
# implementation of the same math (depth_flow_numpy.py, needs python3-numpy)
# and prints both times, the ratio and the agreement of the two outputs.
if(NOT PANCONVERT_BENCHMARKS)
  return()
endif()
find_package(benchmark QUIET)
if(NOT benchmark_FOUND)
  message(STATUS "Google Benchmark not found: benchmarks are not built")
  return()
endif()

add_executable(depth_flow_benchmark depth_flow_benchmark.cc)
target_compile_options(depth_flow_benchmark PRIVATE ${PANCONVERT_WARNING_FLAGS})
target_link_libraries(depth_flow_benchmark PRIVATE panconvert_bench_parts panconvert_core
                                                   benchmark::benchmark TBB::tbb)

find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
  # The driver itself needs only the standard library; it runs the numpy
  # script with the first interpreter that can import numpy (or --python).
  add_custom_target(bench_geometry
    COMMAND Python3::Interpreter
            ${CMAKE_CURRENT_SOURCE_DIR}/run_geometry_bench.py
            --benchmark-binary $<TARGET_FILE:depth_flow_benchmark>
            --work-dir ${CMAKE_CURRENT_BINARY_DIR}/geometry_bench
    DEPENDS depth_flow_benchmark
    USES_TERMINAL
    COMMENT "depth + pose -> flow: C++ (1 and 2 threads) vs float32 numpy")
endif()
