#pragma once

// The side-by-side peer of the end-to-end cases (docs/benchmarks.md): what a
// user would write instead of panconvert, tools/bench/peer_torchvision.py, run
// as a child process on the same synthetic tree for the same number of
// samples. It reads FlyingThings3D and CREStereo with torchvision's dataset
// classes and Hypersim with h5py + numpy (the pairs panconvert converted),
// and writes the same members (image bytes, flow.npy, valid.png, json) into a
// tar, hashing what it writes with SHA-256.

#include "tools/bench/pipeline_bench.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <string>

namespace panconvert::bench {

struct PeerOptions {
  std::string python;              // an interpreter with torchvision
  std::filesystem::path script;    // tools/bench/peer_torchvision.py
  std::filesystem::path work_dir;  // its tar and logs (created)
};

struct PeerResult {
  bool ran = false;
  std::string skipped;  // why it did not run (a module not importable)
  std::string name;     // what ran ("torchvision 0.14.1", "h5py ... + numpy")
  uint64_t samples = 0;
  uint64_t output_bytes = 0;
  double seconds = 0.0;      // wall time of the process
  double cpu_seconds = 0.0;  // its user + system time
  double SamplesPerCpuSecond() const;
};

// Runs the peer on `ours`' tree for ours.samples samples (posed: the pairs
// of ours.converted). A module that does not import or an interpreter that
// cannot be started is a skip (PeerResult::skipped); throws
// std::runtime_error when the peer fails otherwise.
PeerResult RunPeer(const PeerOptions& options, const EndToEndResult& ours);

// The fields the end-to-end case reports beside its own:
// peer_samples_per_cpu_s, ours_samples_per_cpu_s (whole processes, as the
// peer's) and ratio_ours_over_peer_per_cpu_s; or peer_skipped.
nlohmann::json PeerJson(const PeerResult& peer, const EndToEndResult& ours);

}  // namespace panconvert::bench
