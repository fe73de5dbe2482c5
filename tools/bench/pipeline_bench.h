#pragma once

// End-to-end and memory benchmarks of `panconvert bench` (docs/benchmarks.md).
//
// End to end, per dataset kind (flow, stereo, posed): a synthetic dataset in
// its native layout (written once, not timed) is converted by the real
// command (`panconvert <dataset> --root R --out O`, a child process, so wall
// time, CPU time and peak RSS are the command's own), then the I/O floor of
// the same work is measured in this process: read every source file of every
// converted sample (the "sources" of its JSON), decode the ones whose content
// is not stored as is (ground truth: HDF5 in its stored type, PFM, .flo,
// .npy, 16-bit PNG; images that pass through unchanged are only read), and
// write the conversion's output files with the same bytes (fsync + rename,
// as the pipeline publishes) while hashing them with SHA-256. The ratio
// conversion / floor is what the conversion costs beyond moving the bytes.
//
// Archived: for each case whose dataset has official archives, the same
// command on a copy of its tree packed as those archives (synth --archive's
// packing), timed in the same rotation as the extracted tree's conversions.
//
// Memory: the same command on a small and a large synthetic dataset (the
// large one has thousands of samples); peak RSS should not grow with it.

#include "core/progress.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

namespace panconvert::bench {

struct EndToEndCase {
  std::string kind;     // "flow", "flow-chairs", "stereo", "posed"
  std::string dataset;  // registry name
  std::vector<std::string> convert_args;  // extra arguments (--tasks ...)
  int sequences = 1;                      // synth size
  int frames = 3;
};

// The cases `panconvert bench` runs (one per kind).
std::vector<EndToEndCase> DefaultEndToEndCases(bool quick);

// The end-to-end bar of a dataset kind (docs/benchmarks.md): the most CPU
// time a conversion may spend, net of startup, per CPU second of the I/O
// floor of the same work (EndToEndResult::NetCpuRatio). CPU time, unlike
// wall time, does not depend on how many cores share the work. Throws
// std::invalid_argument for a kind without a case.
double MaxNetCpuRatio(const std::string& kind);

struct EndToEndResult {
  EndToEndCase c;
  std::filesystem::path root;       // the synthetic tree converted
  std::filesystem::path converted;  // the last conversion's output folder
  int threads = 1;
  uint64_t samples = 0;
  uint64_t input_bytes = 0;   // bytes of the sources read (per sample)
  uint64_t output_bytes = 0;  // bytes of the files written
  // The command's fastest wall time and its least user + system time, each
  // over the repeats.
  double convert_seconds = 0.0;
  double convert_cpu_seconds = 0.0;
  long convert_max_rss_kib = 0;
  // Wall time of `panconvert --version` (loading the binary and its shared
  // libraries), paid once per command: subtracted for the net ratio.
  double startup_seconds = 0.0;
  double startup_cpu_seconds = 0.0;  // the least user + system time
  double floor_seconds =
      0.0;  // fastest wall time of the floor (read+decode+write)
  double floor_cpu_seconds = 0.0;  // least user + system time of its threads
  double floor_read_seconds = 0.0;
  double floor_decode_seconds = 0.0;
  double floor_write_seconds = 0.0;
  // The tree packed as the dataset's official archives and its conversion's
  // fastest wall and least CPU time; archived_root is empty when the dataset
  // has none.
  std::filesystem::path archived_root;
  double archived_convert_seconds = 0.0;
  double archived_convert_cpu_seconds = 0.0;
  double Ratio() const;     // convert_seconds / floor_seconds
  double NetRatio() const;  // (convert_seconds - startup) / floor_seconds
  // (convert CPU - startup CPU) / floor CPU, the figure the bar judges;
  // -1 when the floor's CPU time was not measured.
  double NetCpuRatio() const;
  // Posed readers decode each depth map once to select pairs and once more
  // to convert (their decoded-map cache makes it exactly once). The floor
  // decodes each source once with the same decoders, so floor_decode_seconds
  // is what the second decode costs: its share of the conversion's net CPU
  // (-1 when not measured). Keeping planning's decoded maps for conversion
  // would save at most this share.
  double RedecodeShare() const;
  // (archived CPU - startup CPU) / (extracted CPU - startup CPU), the
  // figure kMaxArchivedCpuRatio judges, and the same in wall time; -1
  // without an archived run.
  double ArchivedNetCpuRatio() const;
  double ArchivedNetRatio() const;
  nlohmann::json ToJson() const;
};

// The most a posed conversion's second decode of its depth maps may cost,
// as a share of its net CPU, before decoding once pays.
inline constexpr double kMaxRedecodeShare = 0.05;

// The most CPU a conversion of the official archives may spend, net of
// startup, per CPU second of the same conversion of the extracted tree.
inline constexpr double kMaxArchivedCpuRatio = 1.2;

struct MemoryResult {
  std::string dataset;
  uint64_t small_samples = 0;
  uint64_t large_samples = 0;
  long small_max_rss_kib = 0;
  long large_max_rss_kib = 0;
  double large_seconds = 0.0;
  // Peak RSS added per sample from the small run to the large one.
  double BytesPerSample() const;
  nlohmann::json ToJson() const;
};

struct PipelineBenchOptions {
  std::filesystem::path work_dir;    // synth trees and outputs (created)
  std::filesystem::path panconvert;  // the binary (SelfExecutable())
  int threads = 1;                   // memory bench conversion threads
  // Conversion threads of the end-to-end cases, each timed against the same
  // floor runs (the floor is one serial stream); the first also warms up.
  std::vector<int> e2e_threads = {1};
  bool quick = false;  // tiny sizes (tests)
  // Timed conversions and floors per case, interleaved; the fastest of each
  // is kept (on a shared VM slower runs measure the neighbours).
  int e2e_repeats = 3;
  int memory_small_sequences = 100;
  int memory_large_sequences = 2000;
  // After each end-to-end case, or each memory conversion; returning false
  // stops (ProgressCancelled).
  ProgressCallback progress;
};

// Throws std::runtime_error when a synth or conversion command fails (its
// stderr is in the message).
std::vector<EndToEndResult> RunEndToEndBench(
    const PipelineBenchOptions& options);
MemoryResult RunMemoryBench(const PipelineBenchOptions& options);

}  // namespace panconvert::bench
