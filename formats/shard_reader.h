#pragma once

// Reading shards back: one shard file (tar, or HDF5 with --format hdf5) with
// random access by key, a shard folder described by its index.json, checksum
// verification against that index, and the statistics `panconvert inspect`
// prints. See docs/shards.md.

#include "core/progress.h"
#include "formats/shard_sample.h"
#include "formats/tar.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace panconvert {

enum class ShardFormat {
  kTar,   // WebDataset tar, "<prefix>-000000.tar"
  kHdf5,  // one HDF5 file per shard, "<prefix>-000000.h5"
};

// "tar" / "hdf5".
std::string_view ShardFormatName(ShardFormat format);
// Parses "tar" (also "webdataset") / "hdf5"; std::invalid_argument otherwise.
ShardFormat ParseShardFormat(std::string_view name);
// ".tar" / ".h5".
std::string_view ShardFileExtension(ShardFormat format);

// One open shard file. Implementations are safe for concurrent GetSample.
class ShardReader {
 public:
  virtual ~ShardReader() = default;

  // The shard file.
  virtual const std::filesystem::path& path() const = 0;
  // Keys in the order the shard stores them.
  virtual const std::vector<std::string>& keys() const = 0;
  // Reads and decodes one sample; FileError naming the shard and key when
  // absent or corrupt.
  virtual Sample GetSample(std::string_view key) const = 0;

  // Number of samples.
  size_t size() const { return keys().size(); }
  // True when the shard holds `key`.
  bool Contains(std::string_view key) const;
  // Sample at position `index` of keys().
  Sample GetSample(size_t index) const { return GetSample(keys().at(index)); }
};

// A tar shard indexed by its headers: members grouped by key (a key's
// members must be consecutive and each key appears once), random access by
// positional reads.
class TarShardReader : public ShardReader {
 public:
  // Indexes the archive (IndexTar) and groups members; FileError on any
  // structural problem, naming the shard and member.
  explicit TarShardReader(const std::filesystem::path& path);

  const std::filesystem::path& path() const override { return file_.path(); }
  const std::vector<std::string>& keys() const override { return keys_; }
  Sample GetSample(std::string_view key) const override;

  // The members of one key (FileError when absent).
  const std::vector<TarEntry>& Members(std::string_view key) const;
  // Reads one member's bytes.
  Bytes ReadMember(const TarEntry& entry) const;
  // Reads every member of one key, keyed by extension ("img0.png", ...).
  std::map<std::string, Bytes> ReadMembers(std::string_view key) const;

 private:
  RandomAccessFile file_;
  std::vector<std::string> keys_;
  std::unordered_map<std::string, std::vector<TarEntry>> members_;
};

// Opens a shard by its extension (.tar, .h5). FileError when unreadable.
std::unique_ptr<ShardReader> OpenShard(const std::filesystem::path& path);

// One shardlist entry of index.json.
struct ShardIndexEntry {
  std::string url;  // relative to the index's folder
  uint64_t nsamples = 0;
  uint64_t bytes = 0;
  std::string sha256;
};

// A parsed index.json.
struct ShardIndex {
  std::filesystem::path dir;  // folder holding index.json
  nlohmann::json json;        // the whole document
  std::vector<ShardIndexEntry> shards;
  uint64_t num_samples = 0;  // sum of nsamples
};

// Reads `path` (index.json, or a folder holding one). FileError naming the
// file when it is missing, does not parse, or lacks the wids fields.
ShardIndex ReadShardIndex(const std::filesystem::path& path);

// What a path given to verify, inspect, validate, show or infer names.
enum class ShardTargetKind {
  kShardFile,  // one shard file (.tar, .h5)
  kDataset,    // a folder holding index.json (or that index.json)
  kCorpus,     // a corpus folder: DIR/corpus.json, or DIR/<dataset>/index.json
};

struct ShardTarget {
  ShardTargetKind kind = ShardTargetKind::kDataset;
  // The shard file, the dataset folder or the corpus folder.
  std::filesystem::path path;
  // kCorpus: its dataset folders, in corpus.json's order (sorted subfolders
  // holding an index.json while the corpus has no corpus.json yet).
  // kDataset: {path}. kShardFile: empty.
  std::vector<std::filesystem::path> datasets;
};

// Resolves what the user pointed at: a shard file, index.json or a folder
// holding one, corpus.json or a corpus folder. Throws FileError naming the
// path when it does not exist, is none of these, or corpus.json does not
// parse.
ShardTarget ResolveShardTarget(const std::filesystem::path& path);

// Opens every shard of `target` (a corpus: every dataset's, in order).
// FileError naming an index that does not parse or a shard that does not
// open.
std::vector<std::unique_ptr<ShardReader>> OpenShards(const ShardTarget& target);

// All samples of a shard folder, by key, through its index.json.
class ShardDataset {
 public:
  // Reads index.json and opens every shard it lists.
  explicit ShardDataset(const std::filesystem::path& path);

  const ShardIndex& index() const { return index_; }
  // Keys of all shards in index order.
  const std::vector<std::string>& keys() const { return keys_; }
  size_t size() const { return keys_.size(); }
  const std::vector<std::unique_ptr<ShardReader>>& shards() const {
    return shards_;
  }
  // True when some shard holds `key`.
  bool Contains(std::string_view key) const;
  // Reads one sample by key (FileError naming the folder when absent).
  Sample GetSample(std::string_view key) const;

 private:
  ShardIndex index_;
  std::vector<std::unique_ptr<ShardReader>> shards_;
  std::vector<std::string> keys_;
  std::unordered_map<std::string, size_t> shard_of_key_;
};

// Result of checking one file against index.json.
struct ShardCheck {
  std::string url;
  bool ok = false;
  std::string reason;  // empty when ok
};

struct VerifyReport {
  std::filesystem::path dir;
  std::vector<ShardCheck> shards;
  std::string index_error;  // set when index.json itself is unusable

  // True when index.json was usable and every shard verified.
  bool ok() const;
  // {"ok", "dir", "index_error"?, "shards": [{"url", "ok", "reason"?}], "bad":
  // n}.
  nlohmann::json ToJson() const;
};

// Checks every shard listed by index.json: present, size == bytes, sha256
// matches, and (when `structure` is set) the shard parses and holds nsamples
// samples. Never throws for bad data: problems are reported per shard, an
// unusable index (or path) in index_error. A corpus is checked dataset by
// dataset (urls then read "<dataset>/<url>"); a shard file against its
// folder's index.json when that lists it, else for its structure alone.
// `progress` is called after each shard (rejected = bad); returning false
// stops the check (ProgressCancelled).
VerifyReport VerifyShards(const ShardTarget& target,
                          bool structure = true,
                          const ProgressCallback& progress = {});
// Resolves `path` first (ResolveShardTarget; its error goes to index_error).
VerifyReport VerifyShards(const std::filesystem::path& path,
                          bool structure = true,
                          const ProgressCallback& progress = {});

// What a shard folder holds, for `panconvert inspect`.
struct InspectReport {
  uint64_t num_samples = 0;
  uint64_t num_shards = 0;
  // dataset -> task -> samples.
  std::map<std::string, std::map<std::string, uint64_t>> samples;
  // "WxH" of img0 -> samples.
  std::map<std::string, uint64_t> image_sizes;
  uint64_t total_pixels = 0;
  uint64_t valid_pixels = 0;
  // Percentile (50, 90, 99, 99.9, 100) -> |flow| in px over valid pixels, from
  // a histogram with 1/64 px bins up to 2048 px (values are bin upper edges;
  // 100 is the exact maximum).
  std::map<std::string, double> magnitude_percentiles;
  // Flow codecs seen, e.g. {"npy": 10} ("kitti16", "hdf5_float32").
  std::map<std::string, uint64_t> flow_codecs;

  double valid_fraction() const;
  nlohmann::json ToJson() const;
  // A few human-readable lines.
  std::string Report() const;
};

// Decodes every sample of the target (`limit` > 0 stops after that many); a
// corpus aggregates its datasets. `progress` is called after each decoded
// sample; returning false stops (ProgressCancelled).
InspectReport InspectShards(const ShardTarget& target,
                            uint64_t limit = 0,
                            const ProgressCallback& progress = {});
// Resolves `path` first (FileError as ResolveShardTarget).
InspectReport InspectShards(const std::filesystem::path& path,
                            uint64_t limit = 0,
                            const ProgressCallback& progress = {});

}  // namespace panconvert
