#pragma once

// Pipeline-internal: what an output folder holds from earlier runs, as its
// own plan.json and index.json say, and the checks and clean-up a run does
// against it before writing (pipeline/output_folder.h: a run removes or
// replaces only files the folder's records list, and its own temporary
// files).

#include "pipeline/shard_pipeline.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <optional>
#include <set>
#include <string>

namespace panconvert {

// What the folder holds from earlier runs, as its own records say.
struct EarlierOutput {
  std::optional<nlohmann::json> plan;
  std::optional<nlohmann::json> index;
  // Shard urls that plan.json or index.json list, and their records.
  std::set<std::string> listed;

  bool ours() const { return plan.has_value() || index.has_value(); }
};

// Reads DIR/plan.json and DIR/index.json where present. FolderConflict
// naming the file when one is there but is not a document panconvert wrote.
// Only plain file names (no separator, not "." or "..") count as listed: a
// crafted plan.json must not make the pipeline remove files elsewhere.
EarlierOutput ReadEarlierOutput(const std::filesystem::path& dir);

// Throws FolderConflict naming both identities (FolderIdentity) when the
// folder holds another conversion than `plan` (unless options.take_over).
void CheckSameConversion(const std::filesystem::path& dir,
                         const EarlierOutput& earlier,
                         const ShardPlan& plan,
                         const PipelineOptions& options);

// Throws FolderConflict naming the first of `names` that exists in `dir` but
// is not listed by the folder's records.
void CheckNothingForeignInTheWay(const std::filesystem::path& dir,
                                 const EarlierOutput& earlier,
                                 const std::set<std::string>& names);

// Removes the files `earlier` lists that `planned` does not, and our stale
// temporary files: only those of `only_temps_of` when set (a split worker:
// the others may be writing theirs), else every ".NAME.tmp-PID" of a name
// this folder's pipeline writes (plan, index, rejects, listed or planned
// files, and shards and records of `prefix`). IoError when the folder cannot
// be listed.
void RemoveStaleFiles(const std::filesystem::path& dir,
                      const EarlierOutput& earlier,
                      const std::set<std::string>& planned,
                      const std::set<std::string>* only_temps_of,
                      const std::string& prefix);

}  // namespace panconvert
