#pragma once

// Pipeline-internal: the state RunShardPipeline's steps hand on to each
// other (plan, resume, write, index).

#include "pipeline/shard_pipeline.h"

#include <cstdint>
#include <filesystem>
#include <vector>

namespace panconvert {

using IndexStep = PipelineOptions::IndexStep;

// What one run carries from step to step: its inputs, which shards it
// handles and keeps, and the summary it fills.
struct PipelineRun {
  PipelineRun(const SampleSource& source_in,
              const PipelineOptions& options_in,
              const ShardPlan& plan_in)
      : source(source_in),
        options(options_in),
        plan(plan_in),
        dir(options_in.out_dir),
        keep(plan_in.shards.size(), false) {
    summary.planned_samples = source.NumSamples();
    summary.shards = plan.shards.size();
    summary.plan_sha256 = plan.sha256;
    for (size_t s = 0; s < plan.shards.size(); ++s) shards_handled += owns(s);
  }

  // A split worker shares the folder with the other workers; everyone else
  // (the index step too) has it alone.
  bool split() const {
    return static_cast<bool>(options.owns_shard) ||
           options.index_step == IndexStep::kOnly;
  }
  // Whether this process converts shard position `s` (when not kept).
  bool owns(size_t s) const {
    return options.index_step != IndexStep::kOnly &&
           (!options.owns_shard || options.owns_shard(plan.shards[s].index));
  }
  bool cancelled() const { return options.cancelled && options.cancelled(); }

  const SampleSource& source;
  const PipelineOptions& options;
  const ShardPlan& plan;
  const std::filesystem::path& dir;
  uint64_t shards_handled = 0;  // kept or written by this process
  bool same_plan = false;       // plan.json holds this plan's exact bytes
  std::vector<bool> keep;       // per shard position: kept from a run before
  PipelineSummary summary;
};

}  // namespace panconvert
