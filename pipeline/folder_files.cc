#include "pipeline/folder_files.h"

#include "core/sha256.h"
#include "formats/atomic_file.h"
#include "formats/binary_io.h"
#include "formats/file_error.h"
#include "formats/tar.h"

#include <algorithm>
#include <system_error>
#include <vector>

namespace panconvert {
namespace fs = std::filesystem;

fs::path RecordPath(const fs::path& dir, const std::string& url) {
  return dir / (url + kRecordSuffix);
}

std::optional<std::string> ReadTextIfPresent(const fs::path& path) {
  std::error_code error;
  if (!fs::is_regular_file(path, error)) return std::nullopt;
  try {
    const Bytes bytes = ReadFileBytes(path);
    return std::string(bytes.begin(), bytes.end());
  } catch (const FileError&) {
    return std::nullopt;
  }
}

void WriteTextAtomically(const fs::path& path, const std::string& text) {
  WriteFileAtomically(path, AsBytes(text));
}

bool ShardVerifies(const fs::path& dir,
                   const PlannedShard& shard,
                   const std::string& plan_sha) {
  const auto text = ReadTextIfPresent(RecordPath(dir, shard.url));
  if (!text) return false;
  try {
    const nlohmann::json record = nlohmann::json::parse(*text);
    if (record.at("record_version") != kRecordVersion ||
        record.at("plan_sha256") != plan_sha || record.at("url") != shard.url ||
        record.at("shard") != shard.index ||
        record.at("first") != shard.first ||
        record.at("count") != shard.count) {
      return false;
    }
    const fs::path file = dir / shard.url;
    std::error_code error;
    if (!fs::is_regular_file(file, error)) return false;
    if (fs::file_size(file, error) != record.at("bytes").get<uint64_t>() ||
        error)
      return false;
    uint64_t size = 0;
    return FileSha256(file, &size) == record.at("sha256").get<std::string>();
  } catch (const std::exception&) {
    return false;
  }
}

}  // namespace panconvert
