#pragma once

// For tests: a SampleSource over samples already in memory, planned from
// each sample's own key and meta (dataset, task), and the shards of such
// samples as a test's fixture.

#include "pipeline/shard_pipeline.h"

#include <cstdint>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace panconvert {

class SampleListSource : public SampleSource {
 public:
  explicit SampleListSource(std::vector<Sample> samples)
      : samples_(std::move(samples)) {}

  size_t NumSamples() const override { return samples_.size(); }

  // The key is the only source path a reject can name.
  PlannedSample Describe(size_t i) const override {
    PlannedSample planned;
    planned.key = samples_[i].key;
    planned.dataset = samples_[i].meta.at("dataset").get<std::string>();
    const std::string task = samples_[i].meta.at("task").get<std::string>();
    planned.task = task == "stereo"  ? TaskKind::kStereo
                   : task == "posed" ? TaskKind::kPosed
                                     : TaskKind::kFlow;
    planned.source_paths = {planned.key};
    return planned;
  }

  Sample Convert(size_t i) const override { return samples_[i]; }

 private:
  std::vector<Sample> samples_;
};

// Converts `samples` into shards in `dir` on two threads, stopping at the
// first bad sample (a fixture converts whole or the test fails there).
inline PipelineSummary WriteSampleShards(std::vector<Sample> samples,
                                         const std::filesystem::path& dir,
                                         uint64_t shard_samples = 1000) {
  PipelineOptions options;
  options.out_dir = dir;
  options.shard_samples = shard_samples;
  options.threads = 2;
  options.on_error = OnError::kFail;
  return RunShardPipeline(SampleListSource(std::move(samples)), options);
}

}  // namespace panconvert
