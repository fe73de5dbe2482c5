#pragma once

// Kernel benchmarks of `panconvert bench` (docs/benchmarks.md): the geometry
// kernels every conversion runs, timed in this process with 1 and 2 TBB
// threads, next to a float32 numpy implementation of the same math written
// to be fast and a naive float64 one (tools/bench/kernels_numpy.py, run with
// Debian's python3-numpy on the same inputs in the same run). The outputs of
// both sides are compared, so that a ratio is only reported for the same
// result.

#include "core/progress.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

namespace panconvert::bench {

struct KernelBenchOptions {
  int width = 1024;
  int height = 768;
  int repeats = 25;  // timed calls per side (fastest kept)
  // ... and more until the timed calls add up to this much (both sides):
  // best-of-25 of a 0.15 ms kernel still sat 20-30 % above its steady state.
  double min_seconds = 0.25;
  std::filesystem::path work_dir;      // inputs/outputs for numpy (created)
  std::string python = "python3";      // interpreter that can import numpy
  std::filesystem::path numpy_script;  // tools/bench/kernels_numpy.py
  bool run_numpy = true;
  // After each kernel's C++ timing; returning false stops (ProgressCancelled).
  ProgressCallback progress;
};

struct KernelTiming {
  std::string name;
  double cpp_ms_1 = 0.0;         // fastest call's wall time, 1 thread
  double cpp_median_ms_1 = 0.0;  // median wall time, 1 thread
  double cpp_cpu_ms_1 = 0.0;     // median process CPU time, 1 thread
  double cpp_ms_2 = 0.0;         // fastest call's wall time, 2 threads
  // numpy (negative when not measured).
  double numpy_fast_ms = -1.0;  // fastest call
  double numpy_fast_median_ms = -1.0;
  double numpy_fast_cpu_ms = -1.0;
  double numpy_naive_ms = -1.0;
  // Agreement of numpy's fast result with ours (kernel-specific fields) and
  // whether it is within the documented tolerance.
  nlohmann::json agreement;
  bool agrees = false;

  double SpeedupVsNumpy() const;  // numpy_fast_ms / cpp_ms_1, or -1
  double ThreadScaling() const;   // cpp_ms_1 / cpp_ms_2
};

struct KernelBenchResult {
  std::vector<KernelTiming> kernels;
  nlohmann::json numpy_info;  // versions, or the reason numpy did not run
  nlohmann::json ToJson() const;
};

// Runs every kernel. Throws std::runtime_error when the numpy script fails
// (its stderr is in the message); numpy missing is reported, not thrown.
KernelBenchResult RunKernelBench(const KernelBenchOptions& options);

}  // namespace panconvert::bench
