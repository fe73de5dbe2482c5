#include "pipeline/shard_index.h"

#include "core/sha256.h"
#include "formats/shard_sample.h"
#include "formats/tar.h"
#include "pipeline/folder_files.h"
#include "pipeline/shard_plan.h"

#include <map>
#include <string>

namespace panconvert {
namespace fs = std::filesystem;

namespace {

// What the shard records say in sum: the index's shard list, totals per
// dataset and task, and the rejects in plan order.
struct RecordTotals {
  struct Dataset {
    uint64_t samples = 0;
    uint64_t rejects = 0;
    std::map<std::string, uint64_t> tasks;
  };
  nlohmann::json shardlist = nlohmann::json::array();
  std::map<std::string, Dataset> datasets;
  std::map<std::string, uint64_t> tasks;
  std::string rejects_text;
  uint64_t num_samples = 0;
  uint64_t num_rejects = 0;
  uint64_t flow_bound_invalidated = 0;
  uint64_t kept_samples = 0;  // in shards kept from an earlier run

  nlohmann::json DatasetsJson() const {
    nlohmann::json json = nlohmann::json::object();
    for (const auto& [name, total] : datasets) {
      json[name] = {{"samples", total.samples},
                    {"rejects", total.rejects},
                    {"tasks", total.tasks}};
    }
    return json;
  }
};

nlohmann::json ReadShardRecord(const fs::path& record_path) {
  const auto text = ReadTextIfPresent(record_path);
  if (!text) throw IoError(record_path, "shard record vanished during the run");
  try {
    return nlohmann::json::parse(*text);
  } catch (const nlohmann::json::exception& e) {
    throw IoError(record_path,
                  std::string("shard record does not parse: ") + e.what());
  }
}

RecordTotals SumShardRecords(const PipelineRun& run) {
  RecordTotals totals;
  for (const PlannedShard& shard : run.plan.shards) {
    const nlohmann::json record =
        ReadShardRecord(RecordPath(run.dir, shard.url));
    const uint64_t nsamples = record.at("nsamples").get<uint64_t>();
    totals.shardlist.push_back({{"url", shard.url},
                                {"nsamples", nsamples},
                                {"filesize", record.at("bytes")},
                                {"bytes", record.at("bytes")},
                                {"sha256", record.at("sha256")}});
    totals.num_samples += nsamples;
    if (run.keep[shard.index]) totals.kept_samples += nsamples;
    totals.flow_bound_invalidated +=
        record.value("flow_bound_invalidated", uint64_t{0});
    for (const auto& [dataset, tasks] : record.at("samples").items()) {
      for (const auto& [task, n] : tasks.items()) {
        const uint64_t count = n.get<uint64_t>();
        totals.datasets[dataset].tasks[task] += count;
        totals.datasets[dataset].samples += count;
        totals.tasks[task] += count;
      }
    }
    for (const nlohmann::json& reject : record.at("rejects")) {
      totals.rejects_text += reject.dump() + "\n";
      ++totals.num_rejects;
      ++totals.datasets[reject.at("dataset").get<std::string>()].rejects;
    }
  }
  return totals;
}

}  // namespace

void WriteIndex(PipelineRun& run) {
  const RecordTotals totals = SumShardRecords(run);
  run.summary.kept_samples += totals.kept_samples;
  WriteTextAtomically(run.dir / kRejectsFile, totals.rejects_text);
  const nlohmann::json index = {
      {"__kind__", "wids-shard-index-v1"},
      {"wids_version", 1},
      {"index_version", kIndexVersion},
      {"name", run.options.prefix},
      {"format", ShardFormatName(run.options.format)},
      {"shardlist", totals.shardlist},
      {"num_samples", totals.num_samples},
      {"num_rejects", totals.num_rejects},
      {"num_planned", run.summary.planned_samples},
      {"flow_bound_invalidated", totals.flow_bound_invalidated},
      {"datasets", totals.DatasetsJson()},
      {"tasks", totals.tasks},
      {"options", ByteOptionsJson(run.source, run.options)},
      {"versions", ShardLibraryVersions()},
      {"plan_sha256", run.plan.sha256},
      {"rejects", kRejectsFile},
      {"rejects_sha256", Sha256Hex(totals.rejects_text)}};
  run.summary.rejected_samples = totals.num_rejects;
  run.summary.flow_bound_invalidated = totals.flow_bound_invalidated;
  run.summary.index_path = run.dir / kIndexFile;
  WriteTextAtomically(run.summary.index_path, index.dump(1) + "\n");
}

}  // namespace panconvert
