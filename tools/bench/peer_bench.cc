#include "tools/bench/peer_bench.h"

#include "formats/binary_io.h"
#include "formats/shard_reader.h"
#include "tools/bench/subprocess.h"

#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace panconvert::bench {
namespace fs = std::filesystem;
namespace {

// One JSON line per converted sample (its metadata: key, scene, camera,
// frames, sources), so that the peer converts the pairs panconvert selected.
void WriteConvertedSamples(const fs::path& converted, const fs::path& path) {
  std::string lines;
  const ShardIndex index = ReadShardIndex(converted / "index.json");
  for (const ShardIndexEntry& entry : index.shards) {
    const TarShardReader shard(converted / entry.url);
    for (const std::string& key : shard.keys()) {
      const std::map<std::string, Bytes> members = shard.ReadMembers(key);
      const Bytes& meta = members.at("json");
      lines.append(meta.begin(), meta.end());
      lines += "\n";
    }
  }
  WriteFileBytes(path, Bytes(lines.begin(), lines.end()));
}

std::string CommandText(const std::vector<std::string>& argv) {
  std::string text;
  for (const std::string& a : argv) text += (text.empty() ? "" : " ") + a;
  return text;
}

}  // namespace

double PeerResult::SamplesPerCpuSecond() const {
  return cpu_seconds > 0.0 ? samples / cpu_seconds : -1.0;
}

PeerResult RunPeer(const PeerOptions& options, const EndToEndResult& ours) {
  const fs::path dir = options.work_dir / ("peer-" + ours.c.kind);
  fs::create_directories(dir);
  std::vector<std::string> argv = {options.python,
                                   options.script.string(),
                                   "--kind",
                                   ours.c.kind,
                                   "--root",
                                   ours.root.string(),
                                   "--samples",
                                   std::to_string(ours.samples),
                                   "--out",
                                   (dir / "peer.tar").string()};
  if (ours.c.kind == "posed") {
    WriteConvertedSamples(ours.converted, dir / "pairs.jsonl");
    argv.insert(argv.end(), {"--pairs", (dir / "pairs.jsonl").string()});
  }
  ProcessResult run;
  try {
    run = RunProcess(argv, dir / "log");
  } catch (const std::runtime_error& e) {
    // No such interpreter: the peer is optional, as numpy for the kernels.
    PeerResult peer;
    peer.skipped = e.what();
    return peer;
  }
  nlohmann::json report;
  try {
    report = nlohmann::json::parse(run.out);
  } catch (const nlohmann::json::exception&) {
    report = nullptr;
  }
  if (run.exit_code != 0 || !report.is_object()) {
    throw std::runtime_error("bench: the peer `" + CommandText(argv) +
                             "` failed (exit " + std::to_string(run.exit_code) +
                             "): " + run.err);
  }
  PeerResult peer;
  if (report.contains("skipped")) {
    peer.skipped = report.at("skipped").get<std::string>();
    return peer;
  }
  peer.ran = true;
  peer.name = report.at("peer").get<std::string>();
  peer.samples = report.at("samples").get<uint64_t>();
  peer.output_bytes = report.at("bytes").get<uint64_t>();
  peer.seconds = run.seconds;
  peer.cpu_seconds = run.cpu_seconds;
  fs::remove(dir / "peer.tar");
  return peer;
}

nlohmann::json PeerJson(const PeerResult& peer, const EndToEndResult& ours) {
  if (!peer.ran) return {{"peer_skipped", peer.skipped}};
  const double ours_per_cpu_s = ours.convert_cpu_seconds > 0.0
                                    ? ours.samples / ours.convert_cpu_seconds
                                    : -1.0;
  return {{"peer", peer.name},
          {"peer_samples", peer.samples},
          {"peer_output_mb", peer.output_bytes * 1e-6},
          {"peer_s", peer.seconds},
          {"peer_cpu_s", peer.cpu_seconds},
          {"peer_samples_per_cpu_s", peer.SamplesPerCpuSecond()},
          {"ours_samples_per_cpu_s", ours_per_cpu_s},
          {"ratio_ours_over_peer_per_cpu_s",
           ours_per_cpu_s / peer.SamplesPerCpuSecond()}};
}

}  // namespace panconvert::bench
