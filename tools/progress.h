#pragma once

// Progress of long conversions on stderr (DESIGN.md §4: progress goes to
// stderr, results to stdout): a line that rewrites itself on a terminal
// ("hypersim: 1200/5000 (24%) 35.2 samples/s ETA 1m48s, 3 rejects"), a line
// per percent when stderr is not a terminal (bar), or one JSON document per
// update for schedulers and logs (json: dataset, done, total, rejects,
// samples_per_second, eta_seconds, elapsed_seconds).

#include "converters/shard_pipeline.h"

#include <functional>
#include <string>

namespace panconvert {

// mode: auto (bar on a terminal, none otherwise), bar, json, none. Throws
// std::invalid_argument for other modes. Returns an empty function for none.
std::function<bool(const PipelineProgress&)> MakeProgressReporter(
    const std::string& mode, const std::string& label);

}  // namespace panconvert
