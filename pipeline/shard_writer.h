#pragma once

// Pipeline-internal: the write step. Converts the shards to write in plan
// order, converting samples in parallel, and publishes each shard (temp +
// fsync + rename) before its record.

#include "pipeline/pipeline_run.h"

#include <cstddef>
#include <vector>

namespace panconvert {

// Converts, writes and publishes the shards at plan positions `to_write`
// (their earlier files already removed), counting them and their samples
// and rejects into run.summary. Throws PipelineCancelled when
// options.progress or options.cancelled asks to stop (after the shards
// completed before are published; the one being written is discarded with
// its temporary file), FileError for the first bad sample under
// OnError::kFail, IoError for I/O failures.
void WriteShards(PipelineRun& run, const std::vector<size_t>& to_write);

}  // namespace panconvert
