# Benchmarks (Google Benchmark) and their numpy references.
#
# depth_flow_benchmark: DepthPoseToFlow with the occlusion test at 1024x768,
# 1 and 2 TBB threads. bench_geometry: runs it next to the float32 numpy
# implementation of the same math (depth_flow_numpy.py, needs python3-numpy)
# and prints both times, the ratio and the agreement of the two outputs.
find_package(benchmark QUIET)
if(NOT benchmark_FOUND)
  message(STATUS "Google Benchmark not found: benchmarks are not built")
  return()
endif()

add_executable(depth_flow_benchmark depth_flow_benchmark.cc)
target_compile_options(depth_flow_benchmark PRIVATE ${PANCONVERT_WARNING_FLAGS})
target_link_libraries(depth_flow_benchmark PRIVATE panconvert_bench panconvert_core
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
