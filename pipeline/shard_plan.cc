#include "pipeline/shard_plan.h"

#include "core/sha256.h"
#include "formats/shard_sample.h"
#include "pipeline/folder_files.h"

#include <cstdio>
#include <set>
#include <stdexcept>
#include <unordered_set>

namespace panconvert {
namespace {

std::string ShardUrl(const PipelineOptions& options, uint64_t index) {
  char digits[16];
  std::snprintf(
      digits, sizeof(digits), "%06llu", static_cast<unsigned long long>(index));
  return options.prefix + "-" + digits +
         std::string(ShardFileExtension(options.format));
}

}  // namespace

nlohmann::json ByteOptionsJson(const SampleSource& source,
                               const PipelineOptions& options) {
  return {{"prefix", options.prefix},
          {"format", ShardFormatName(options.format)},
          {"flow_codec", FlowCodecName(options.flow_codec)},
          {"shard_samples", options.shard_samples},
          {"shard_bytes", options.shard_bytes},
          {"source", source.ByteOptions()},
          {"extra", options.extra_options},
          {"selection", options.selection_options}};
}

ShardPlan PlanShards(const SampleSource& source,
                     const PipelineOptions& options) {
  const std::string problem = options.Check();
  if (!problem.empty())
    throw std::invalid_argument("pipeline options: " + problem);
  ShardPlan plan;
  const size_t n = source.NumSamples();
  std::unordered_set<std::string> keys;
  Sha256 all_keys;
  Sha256 shard_keys;
  nlohmann::json shards = nlohmann::json::array();
  std::string group;
  uint64_t shard_bytes = 0;
  std::set<std::string> datasets;
  auto close_shard = [&] {
    PlannedShard& s = plan.shards.back();
    shards.push_back({{"index", s.index},
                      {"url", s.url},
                      {"first", s.first},
                      {"count", s.count},
                      {"keys_sha256", Sha256DigestHex(shard_keys.Finish())}});
  };
  for (size_t i = 0; i < n; ++i) {
    const PlannedSample planned = source.Describe(i);
    if (!IsValidSampleKey(planned.key)) {
      throw std::invalid_argument("sample " + std::to_string(i) + ": key '" +
                                  planned.key +
                                  "' is not 1-90 characters of [a-z0-9_]");
    }
    if (!keys.insert(planned.key).second) {
      throw std::invalid_argument("sample key '" + planned.key +
                                  "' appears twice");
    }
    const bool full =
        !plan.shards.empty() &&
        (plan.shards.back().count >= options.shard_samples ||
         (options.shard_bytes > 0 &&
          shard_bytes + planned.estimated_bytes > options.shard_bytes) ||
         planned.group != group);
    if (plan.shards.empty() || full) {
      if (!plan.shards.empty()) close_shard();
      PlannedShard shard;
      shard.index = plan.shards.size();
      shard.url = ShardUrl(options, shard.index);
      shard.first = i;
      plan.shards.push_back(shard);
      group = planned.group;
      shard_bytes = 0;
    }
    ++plan.shards.back().count;
    datasets.insert(planned.dataset);
    shard_bytes += planned.estimated_bytes;
    shard_keys.Update(planned.key);
    shard_keys.Update("\n");
    all_keys.Update(planned.key);
    all_keys.Update("\n");
  }
  if (!plan.shards.empty()) close_shard();
  plan.json = {{"plan_version", kPlanVersion},
               {"options", ByteOptionsJson(source, options)},
               {"versions", ShardLibraryVersions()},
               {"datasets", datasets},
               {"num_samples", n},
               {"keys_sha256", Sha256DigestHex(all_keys.Finish())},
               {"shards", shards}};
  plan.text = plan.json.dump(1) + "\n";
  plan.sha256 = Sha256Hex(plan.text);
  return plan;
}

}  // namespace panconvert
