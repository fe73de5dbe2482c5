// `panconvert bench ...`: runs the benchmark program (tools/bench/, its own
// target) with the same arguments, so that this binary carries none of the
// benchmark code. The program times this binary's conversions (--panconvert).

#include "tools/commands.h"

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <unistd.h>
#include <vector>

namespace panconvert::tools {
namespace fs = std::filesystem;
namespace {

constexpr const char* kBenchProgram = "panconvert_bench";

// Where the benchmark program is looked for, in this order: beside this
// binary (an install puts both in PREFIX/bin), in the build tree's
// tools/bench/, in PREFIX/libexec/panconvert/.
std::vector<fs::path> BenchProgramCandidates(const fs::path& self) {
  const fs::path dir = self.parent_path();
  return {dir / kBenchProgram,
          dir / "bench" / kBenchProgram,
          dir.parent_path() / "libexec" / "panconvert" / kBenchProgram};
}

// The first candidate that is an executable file; throws (exit 3) naming
// every place looked at.
fs::path FindBenchProgram(const fs::path& self) {
  std::string looked;
  for (const fs::path& candidate : BenchProgramCandidates(self)) {
    if (::access(candidate.c_str(), X_OK) == 0) return candidate;
    looked += (looked.empty() ? "" : ", ") + candidate.string();
  }
  throw std::runtime_error(
      std::string("bench: the benchmark program ") + kBenchProgram +
      " is not installed (looked for " + looked +
      "; build it with `cmake --build build --target panconvert_bench`)");
}

// Replaces this process with the benchmark program; returns only by
// throwing.
[[noreturn]] void ExecBench(const std::vector<std::string>& args) {
  const fs::path self = fs::read_symlink("/proc/self/exe");
  const fs::path program = FindBenchProgram(self);
  // Arguments after this one win (CLI11 keeps the last --panconvert).
  std::vector<std::string> argv = {
      program.string(), "--panconvert", self.string()};
  argv.insert(argv.end(), args.begin(), args.end());
  std::vector<char*> c_argv;
  for (std::string& a : argv) c_argv.push_back(a.data());
  c_argv.push_back(nullptr);
  ::execv(program.c_str(), c_argv.data());
  throw std::runtime_error("bench: cannot run " + program.string() + ": " +
                           std::strerror(errno));
}

}  // namespace

CLI::App* AddBenchCommand(CLI::App& app, int* /*exit_code*/) {
  CLI::App* cmd = app.add_subcommand(
      "bench",
      "Measure speed side by side in one run: geometry kernels vs numpy, "
      "conversion per dataset kind vs the I/O floor and vs a torchvision "
      "peer, peak RSS on a small vs a large dataset (runs the "
      "panconvert_bench program with these arguments; `panconvert bench "
      "--help` lists its options; docs/benchmarks.md)");
  // Every argument, --help included, goes to the benchmark program.
  cmd->prefix_command();
  cmd->set_help_flag();
  cmd->callback([cmd] { ExecBench(cmd->remaining()); });
  return cmd;
}

}  // namespace panconvert::tools
