#pragma once

// Pipeline-internal: the index step. index.json and rejects.jsonl are
// written from the shard records on disk (not from what this run
// converted), so a resumed run, or the index step after the workers of a
// split build, indexes every shard of the plan alike.

#include "pipeline/pipeline_run.h"

namespace panconvert {

// Writes rejects.jsonl, then index.json (last: a folder with an index is
// complete), from the records of every shard of run.plan; fills the
// summary's kept samples, rejects, flow_bound_invalidated and index path.
// IoError when a record is missing or does not parse.
void WriteIndex(PipelineRun& run);

}  // namespace panconvert
