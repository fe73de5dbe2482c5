#pragma once

// The conversion driver: planned samples -> deterministic shards, published
// atomically, resumable, with index.json written last (DESIGN.md §3,
// docs/shards.md). It knows nothing about datasets: a SampleSource lists the
// samples and converts one on request.
//
// Output folder (prefix P, format tar; .h5 instead of .tar for hdf5):
//   plan.json                 the plan: options that change bytes, samples
//                             per shard and a hash of their keys
//   P-000000.tar ...          shards (published by temp + fsync + rename)
//   P-000000.tar.record.json  per shard: plan hash, sha256, bytes, samples,
//                             counts, rejects; written after its shard
//   rejects.jsonl             every rejected sample, in plan order
//   index.json                wids-compatible index, written last
//
// Resume: a shard is kept when its record matches the current plan hash and
// the shard's size and sha256 match the record; every other shard of the
// plan is rewritten, stale temp files and the files of an earlier plan that
// the current one does not list are removed, and index.json is removed
// before the first change. Files that no plan or index of the folder lists
// are never removed or replaced. The same
// source, options and plan give byte-identical files for any thread count and
// for interrupted-and-resumed runs.

#include "core/progress.h"
#include "formats/shard_reader.h"
#include "formats/shard_sample.h"
#include "pipeline/task.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace panconvert {

class FileError;

// What a source knows about one sample before converting it.
struct PlannedSample {
  std::string key;      // valid sample key (IsValidSampleKey)
  std::string dataset;  // registry name, e.g. "hypersim"
  TaskKind task = TaskKind::kFlow;
  // Source files, relative to the dataset root (reported with rejects).
  std::vector<std::string> source_paths;
  // Samples of different groups never share a shard (e.g. split or
  // resolution); empty = one group.
  std::string group;
  // Expected encoded bytes (for --shard-bytes); 0 = unknown.
  uint64_t estimated_bytes = 0;
  // Set when planning already found that this entry cannot be converted (a
  // file read while planning failed): the reader's Convert throws it, so it
  // is rejected like any other sample (PlanningReject, readers/reader.h).
  std::shared_ptr<const FileError> planning_error;
};

// A list of samples that can be converted independently and concurrently.
class SampleSource {
 public:
  virtual ~SampleSource() = default;

  // Number of samples, fixed for the source's lifetime.
  virtual size_t NumSamples() const = 0;
  // Cheap description of sample i, deterministic; called concurrently.
  virtual PlannedSample Describe(size_t i) const = 0;
  // Converts sample i; called concurrently from several threads. Throws
  // FileError or SampleError for bad input data (the sample is rejected);
  // any other exception aborts the run.
  virtual Sample Convert(size_t i) const = 0;
  // Options of the source that change the bytes (seed, tasks, thresholds);
  // recorded in plan.json and index.json.
  virtual nlohmann::json ByteOptions() const {
    return nlohmann::json::object();
  }
};

enum class OnError {
  kSkip,  // record the sample in rejects.jsonl and go on
  kFail,  // stop at the first bad sample (exit code 2 in the CLI)
};

// "skip" / "fail" <-> OnError; ParseOnError throws std::invalid_argument.
std::string_view OnErrorName(OnError on_error);
OnError ParseOnError(std::string_view name);

// Where a run is: samples done (written, rejected or kept from an earlier
// run) of the samples this process handles, and the rejects of this run.
using PipelineProgress = ProgressUpdate;

struct PipelineOptions {
  std::filesystem::path out_dir;           // created when missing
  std::string prefix = "shard";            // shard names P-000000.tar
  ShardFormat format = ShardFormat::kTar;  // tar or hdf5
  FlowCodec flow_codec = FlowCodec::kNpy;  // kitti16: tar only
  uint64_t shard_samples = 1000;           // samples per shard (>= 1)
  uint64_t shard_bytes = 0;                // byte budget (estimate), 0 = none
  int threads = 0;                         // 0 = all cores
  OnError on_error = OnError::kSkip;
  // Rewrite every shard even when it verifies.
  bool force = false;
  // Replace the output of another conversion that the folder holds (another
  // dataset, prefix, format, flow codec, shard size or extra options; see
  // FolderIdentity): the files its plan and index list may then be removed.
  // Without it such a folder is refused (FolderConflict, exit 1).
  bool take_over = false;
  // Caller options that change bytes, recorded in plan.json and index.json;
  // part of the folder's identity.
  nlohmann::json extra_options = nlohmann::json::object();
  // Caller options that select samples or change what they hold (the
  // reader's options: root rules, tasks, split, limits, files and their
  // content hashes), recorded in plan.json and index.json: a change re-plans
  // and keeps no shard.
  nlohmann::json selection_options = nlohmann::json::object();
  // Worker split (corpus builds, DESIGN.md §3): when set, this process only
  // verifies, converts and cleans up the shards for which it returns true;
  // the other shards of the plan are left alone (another worker owns them).
  std::function<bool(uint64_t shard_index)> owns_shard;
  // What happens after converting: kWrite writes rejects.jsonl and index.json;
  // kSkip writes neither (a worker of a split build); kOnly converts nothing,
  // requires every shard of the plan to verify (IoError listing the missing
  // ones otherwise) and writes them (the index step after all workers).
  enum class IndexStep { kWrite, kSkip, kOnly };
  IndexStep index_step = IndexStep::kWrite;
  // Called once before converting and after each sample is written or
  // rejected (serially); returning false cancels the run (PipelineCancelled).
  std::function<bool(const PipelineProgress& progress)> progress;
  // Polled while verifying kept shards and before each sample (from the
  // pipeline's threads, so it must be thread-safe); returning true stops the
  // run there: the shards published so far stay, the one being written is
  // discarded with its temporary file, and PipelineCancelled says how many
  // are complete.
  std::function<bool()> cancelled;

  // Empty when valid, else the first problem naming the field.
  std::string Check() const;
};

// Thrown when the progress callback or `cancelled` asks to stop: "N of M
// shards complete; run the same command again to resume", where M counts
// the shards this process handles (kept or to write).
class PipelineCancelled : public ProgressCancelled {
 public:
  PipelineCancelled(uint64_t shards_complete, uint64_t shards_total);
  // A stop before shards were counted (e.g. while planning a corpus).
  explicit PipelineCancelled(const std::string& what);

  uint64_t shards_complete() const { return shards_complete_; }
  uint64_t shards_total() const { return shards_total_; }

 private:
  uint64_t shards_complete_ = 0;
  uint64_t shards_total_ = 0;
};

// One shard of the plan.
struct PlannedShard {
  uint64_t index = 0;
  std::string url;     // file name, relative to out_dir
  uint64_t first = 0;  // first sample index
  uint64_t count = 0;  // number of planned samples
};

struct ShardPlan {
  std::vector<PlannedShard> shards;
  nlohmann::json json;  // the plan.json document
  std::string text;     // its exact bytes
  std::string sha256;   // SHA-256 of text
};

// Assigns samples, in source order, to shards: a new shard starts when the
// current one holds shard_samples samples, when adding the next sample's
// estimate would pass shard_bytes, or when the group changes. Throws
// std::invalid_argument on invalid or duplicate keys.
ShardPlan PlanShards(const SampleSource& source,
                     const PipelineOptions& options);

struct PipelineSummary {
  std::string plan_sha256;
  uint64_t planned_samples = 0;
  uint64_t written_samples = 0;  // converted and written by this run
  // In shards kept from an earlier run (counted when the index is written;
  // 0 for a split build's worker).
  uint64_t kept_samples = 0;
  uint64_t rejected_samples = 0;
  uint64_t shards = 0;
  uint64_t shards_kept = 0;     // verified and kept from an earlier run
  uint64_t shards_written = 0;  // written by this run
  // Pixels of the written samples that the flow validity bound invalidated
  // (their JSON's flow_bound_invalidated, summed; kept shards included).
  uint64_t flow_bound_invalidated = 0;
  double seconds = 0.0;
  std::filesystem::path index_path;

  nlohmann::json ToJson() const;
  // One line: "12 shards (3 kept, 9 written), 1000 samples (700 written,
  // 300 kept), 2 rejected in 1.25 s".
  std::string BriefReport() const;
};

// The part of a plan's (or index's) recorded options that says which
// conversion a folder holds: datasets (the plan's), prefix, format,
// flow_codec, shard_samples, shard_bytes, extra. A run whose identity
// differs from the folder's is refused unless take_over; the other options
// (the source's and selection) only re-plan.
nlohmann::json FolderIdentity(const nlohmann::json& options,
                              const nlohmann::json& datasets);

// Plans, converts, publishes and indexes. Takes the folder's lock first
// (pipeline/output_folder.h: exclusive, or shared for a worker with
// owns_shard), then removes or replaces only files that the folder's own
// plan.json / index.json list and its own temporary files. Throws
// std::invalid_argument for bad options, FolderConflict (exit 1) for a folder
// of another conversion (without take_over) or a foreign file in the way,
// FolderLocked (exit 3), IoError (exit 3) for I/O failures naming the path,
// the data error under OnError::kFail as a FileError (exit 2; a SampleError
// is rethrown as FileError naming the first source path),
// PipelineCancelled.
PipelineSummary RunShardPipeline(const SampleSource& source,
                                 const PipelineOptions& options);

// Library versions recorded in index.json (panconvert, OpenCV, HDF5,
// nlohmann-json, zlib where known).
nlohmann::json ShardLibraryVersions();

}  // namespace panconvert
