#pragma once

// Pipeline-internal: the options a plan records (PlanShards, declared in the
// public pipeline/shard_pipeline.h, is defined in shard_plan.cc).

#include "pipeline/shard_pipeline.h"

#include <nlohmann/json.hpp>

namespace panconvert {

// The "options" object of plan.json and index.json: the pipeline's options
// that change bytes, the source's ByteOptions and the caller's extra and
// selection options.
nlohmann::json ByteOptionsJson(const SampleSource& source,
                               const PipelineOptions& options);

}  // namespace panconvert
