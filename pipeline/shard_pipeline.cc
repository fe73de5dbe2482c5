#include "pipeline/shard_pipeline.h"

#include "core/text.h"
#include "formats/atomic_file.h"
#include "formats/hdf5_shard.h"
#include "pipeline/earlier_output.h"
#include "pipeline/folder_files.h"
#include "pipeline/output_folder.h"
#include "pipeline/pipeline_run.h"
#include "pipeline/shard_index.h"
#include "pipeline/shard_writer.h"

#include <opencv2/core/version.hpp>

#include <chrono>
#include <set>
#include <sstream>
#include <stdexcept>

#if __has_include(<zlib.h>)
#include <zlib.h>
#endif

#ifndef PANCONVERT_VERSION
#define PANCONVERT_VERSION "unknown"
#endif

namespace panconvert {
namespace fs = std::filesystem;

PipelineCancelled::PipelineCancelled(uint64_t shards_complete,
                                     uint64_t shards_total)
    : ProgressCancelled(std::to_string(shards_complete) + " of " +
                        std::to_string(shards_total) +
                        " shards complete; run the same command again to "
                        "resume"),
      shards_complete_(shards_complete),
      shards_total_(shards_total) {}

PipelineCancelled::PipelineCancelled(const std::string& what)
    : ProgressCancelled(what) {}

nlohmann::json FolderIdentity(const nlohmann::json& options,
                              const nlohmann::json& datasets) {
  nlohmann::json identity = {{"datasets", datasets}};
  for (const char* key : {"prefix",
                          "format",
                          "flow_codec",
                          "shard_samples",
                          "shard_bytes",
                          "extra"}) {
    identity[key] = options.value(key, nlohmann::json());
  }
  return identity;
}

std::string_view OnErrorName(OnError on_error) {
  return on_error == OnError::kSkip ? "skip" : "fail";
}

OnError ParseOnError(std::string_view name) {
  if (name == "skip") return OnError::kSkip;
  if (name == "fail") return OnError::kFail;
  throw std::invalid_argument("--on-error must be skip or fail, not '" +
                              std::string(name) + "'");
}

std::string PipelineOptions::Check() const {
  if (out_dir.empty()) return "out_dir: must be set";
  for (char c : prefix) {
    if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' ||
          c == '-')) {
      return "prefix: '" + prefix + "' may hold only [a-z0-9_-]";
    }
  }
  if (prefix.empty()) return "prefix: must not be empty";
  if (shard_samples < 1) return "shard_samples: must be >= 1, got 0";
  if (threads < 0)
    return "threads: must be >= 0, got " + std::to_string(threads);
  if (format == ShardFormat::kHdf5 && flow_codec != FlowCodec::kNpy) {
    return "flow_codec: kitti16 is for tar shards only; HDF5 shards store "
           "float32 flow";
  }
  return "";
}

nlohmann::json PipelineSummary::ToJson() const {
  return {{"planned_samples", planned_samples},
          {"written_samples", written_samples},
          {"kept_samples", kept_samples},
          {"rejected_samples", rejected_samples},
          {"shards", shards},
          {"shards_kept", shards_kept},
          {"shards_written", shards_written},
          {"flow_bound_invalidated", flow_bound_invalidated},
          {"seconds", seconds},
          {"index", index_path.string()}};
}

std::string PipelineSummary::BriefReport() const {
  std::ostringstream out;
  out << CountOf(shards, "shard") << " (" << shards_kept << " kept, "
      << shards_written << " written), "
      << CountOf(written_samples + kept_samples, "sample") << " ("
      << written_samples << " written, " << kept_samples << " kept), "
      << rejected_samples << " rejected in " << Seconds(seconds);
  return out.str();
}

nlohmann::json ShardLibraryVersions() {
  nlohmann::json versions = {
      {"panconvert", PANCONVERT_VERSION},
      {"opencv", CV_VERSION},
      {"hdf5", Hdf5LibraryVersion()},
      {"nlohmann_json",
       std::to_string(NLOHMANN_JSON_VERSION_MAJOR) + "." +
           std::to_string(NLOHMANN_JSON_VERSION_MINOR) + "." +
           std::to_string(NLOHMANN_JSON_VERSION_PATCH)}};
#ifdef ZLIB_VERSION
  versions["zlib"] = ZLIB_VERSION;  // headers the build used
#endif
  return versions;
}

namespace {

// The file names of the plan's shards and records, and of those this
// process owns.
struct ShardNames {
  std::set<std::string> planned;
  std::set<std::string> owned;
};

ShardNames NamesOf(const PipelineRun& run) {
  ShardNames names;
  for (size_t s = 0; s < run.plan.shards.size(); ++s) {
    const std::string& url = run.plan.shards[s].url;
    names.planned.insert(url);
    names.planned.insert(url + kRecordSuffix);
    if (run.owns(s)) {
      names.owned.insert(url);
      names.owned.insert(url + kRecordSuffix);
    }
  }
  return names;
}

// What the folder holds: only another conversion's output (refused) or files
// no record lists in the way (never touched) stop the run here.
ShardNames CheckFolder(const PipelineRun& run, const EarlierOutput& earlier) {
  CheckSameConversion(run.dir, earlier, run.plan, run.options);
  ShardNames names = NamesOf(run);
  CheckNothingForeignInTheWay(run.dir, earlier, names.owned);
  if (run.options.index_step != IndexStep::kSkip && !earlier.ours()) {
    CheckNothingForeignInTheWay(run.dir, earlier, {kRejectsFile});
  }
  return names;
}

// The index step: every shard of the plan must verify, else an IoError
// names the missing ones (the workers that have not run).
void KeepEveryShardOrThrow(PipelineRun& run) {
  const ShardPlan& plan = run.plan;
  std::string missing;
  size_t num_missing = 0;
  for (size_t s = 0; s < plan.shards.size(); ++s) {
    if (run.cancelled()) throw PipelineCancelled(0, plan.shards.size());
    run.keep[s] =
        run.same_plan && ShardVerifies(run.dir, plan.shards[s], plan.sha256);
    if (!run.keep[s] && num_missing++ < 8) {
      missing += (missing.empty() ? "" : ", ") + plan.shards[s].url;
    }
  }
  if (num_missing > 0) {
    throw IoError(run.dir,
                  std::to_string(num_missing) + " of " +
                      std::to_string(plan.shards.size()) +
                      " planned shards are not published or do not "
                      "verify (" +
                      missing + (num_missing > 8 ? ", ..." : "") +
                      "); run the missing workers first");
  }
}

// Resume: which shards survive from an earlier run (run.keep).
void FindKeptShards(PipelineRun& run, const EarlierOutput& earlier) {
  run.same_plan =
      earlier.plan && ReadTextIfPresent(run.dir / kPlanFile) == run.plan.text;
  uint64_t verified = 0;
  if (run.options.index_step == IndexStep::kOnly) {
    KeepEveryShardOrThrow(run);
  } else if (run.same_plan && !run.options.force) {
    for (size_t s = 0; s < run.plan.shards.size(); ++s) {
      if (run.cancelled())
        throw PipelineCancelled(verified, run.shards_handled);
      if (run.owns(s)) {
        run.keep[s] =
            ShardVerifies(run.dir, run.plan.shards[s], run.plan.sha256);
        verified += run.keep[s];
      }
    }
  }
  if (run.cancelled()) throw PipelineCancelled(verified, run.shards_handled);
}

// Invalidates the index before anything changes; removes what the earlier
// records list and this plan does not (before the plan that lists them is
// replaced, so a crash in between orphans nothing) and stale temporary
// files; then writes the plan; then removes the shards to rewrite, whose
// positions it returns.
// A split worker writes the plan only when it differs (identical bytes from
// every worker) and removes only its own shards' temp files; the index step
// runs after every worker, so all temp files are stale then.
std::vector<size_t> PrepareFolder(PipelineRun& run,
                                  const EarlierOutput& earlier,
                                  const ShardNames& names) {
  const fs::path& dir = run.dir;
  const bool index_only = run.options.index_step == IndexStep::kOnly;
  if (!index_only) RemoveFileDurably(dir / kIndexFile);
  RemoveStaleFiles(dir,
                   earlier,
                   names.planned,
                   run.split() && !index_only ? &names.owned : nullptr,
                   run.options.prefix);
  if (!run.same_plan) WriteTextAtomically(dir / kPlanFile, run.plan.text);
  std::vector<size_t> to_write;
  for (size_t s = 0; s < run.plan.shards.size(); ++s) {
    if (run.keep[s]) {
      ++run.summary.shards_kept;
      continue;
    }
    if (!run.owns(s)) continue;
    to_write.push_back(s);
    RemoveFileDurably(RecordPath(dir, run.plan.shards[s].url));
    RemoveFileDurably(dir / run.plan.shards[s].url);
  }
  return to_write;
}

}  // namespace

// The steps in order: plan (PlanShards, shard_plan.cc), lock the folder,
// resume (what the folder holds, earlier_output.h; which shards verify; the
// folder prepared), write and publish (shard_writer.h), index
// (shard_index.h).
PipelineSummary RunShardPipeline(const SampleSource& source,
                                 const PipelineOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const ShardPlan plan = PlanShards(source, options);
  const OutputFolderLock lock(options.out_dir,
                              options.owns_shard
                                  ? OutputFolderLock::Mode::kShared
                                  : OutputFolderLock::Mode::kExclusive);
  PipelineRun run(source, options, plan);
  const EarlierOutput earlier = ReadEarlierOutput(run.dir);
  const ShardNames names = CheckFolder(run, earlier);
  FindKeptShards(run, earlier);
  const std::vector<size_t> to_write = PrepareFolder(run, earlier, names);
  WriteShards(run, to_write);
  if (options.index_step != IndexStep::kSkip) WriteIndex(run);
  run.summary.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  return run.summary;
}

}  // namespace panconvert
