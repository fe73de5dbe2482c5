#pragma once

// Pipeline-internal: the files a conversion writes into its output folder
// beside the shards (their names and versions, docs/shards.md), the shard
// record that makes a shard verifiable on resume, and the text and hash
// helpers the pipeline's steps share. Not part of the public
// pipeline/shard_pipeline.h.

#include "pipeline/shard_pipeline.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

namespace panconvert {

inline constexpr int kPlanVersion = 1;
inline constexpr int kRecordVersion = 1;
inline constexpr int kIndexVersion = 1;
inline constexpr const char* kPlanFile = "plan.json";
inline constexpr const char* kIndexFile = "index.json";
inline constexpr const char* kRejectsFile = "rejects.jsonl";
inline constexpr const char* kRecordSuffix = ".record.json";

// DIR/URL.record.json: the record of shard URL.
std::filesystem::path RecordPath(const std::filesystem::path& dir,
                                 const std::string& url);

// The file's bytes as text; nullopt when it is not a regular file or cannot
// be read (the caller treats it as absent).
std::optional<std::string> ReadTextIfPresent(const std::filesystem::path& path);

// Writes `text` by temp + fsync + rename (IoError naming the path).
void WriteTextAtomically(const std::filesystem::path& path,
                         const std::string& text);

// Whether the published shard in `dir` matches its record, and the record
// the plan (`plan_sha`) and the shard's place in it: size and sha256 of the
// file are checked, so a truncated or altered shard is rewritten.
bool ShardVerifies(const std::filesystem::path& dir,
                   const PlannedShard& shard,
                   const std::string& plan_sha);

}  // namespace panconvert
