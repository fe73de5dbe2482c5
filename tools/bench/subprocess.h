#pragma once

// Runs a program and waits for it, for the benchmarks: the numpy reference
// and the conversions (which report their own peak memory; see
// ProcessResult::max_rss_kib for why wait4's is not it).

#include <filesystem>
#include <string>
#include <vector>

namespace panconvert::bench {

struct ProcessResult {
  int exit_code = -1;        // -1 when killed by a signal
  int term_signal = 0;       // the signal, when killed
  std::string out;           // stdout
  std::string err;           // stderr
  double seconds = 0.0;      // wall time
  double cpu_seconds = 0.0;  // user + system time of the child
  // wait4's ru_maxrss of the child. Linux records the peak of the address
  // space an exec replaces, which for posix_spawn (vfork) is this process's:
  // the value is max(our peak, the child's). Conversions report their own.
  long max_rss_kib = 0;
};

// argv[0] is looked up in PATH. stdout and stderr go to files in
// `scratch_dir` (created), read back after the child exits. Throws
// std::runtime_error when the program cannot be started.
ProcessResult RunProcess(const std::vector<std::string>& argv,
                         const std::filesystem::path& scratch_dir);

// CPU time of this process (all its threads) so far, in seconds.
double ProcessCpuSeconds();

// The running executable (/proc/self/exe).
std::filesystem::path SelfExecutable();

}  // namespace panconvert::bench
