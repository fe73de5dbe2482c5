#include "pipeline/shard_pipeline.h"

#include "core/sha256.h"
#include "core/text.h"
#include "formats/file_error.h"
#include "formats/hdf5_shard.h"
#include "formats/tar.h"
#include "pipeline/output_folder.h"

#include <opencv2/core/version.hpp>
#include <tbb/parallel_pipeline.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <future>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <system_error>
#include <unordered_set>
#include <utility>

#if __has_include(<zlib.h>)
#include <zlib.h>
#endif

#ifndef PANCONVERT_VERSION
#define PANCONVERT_VERSION "unknown"
#endif

namespace panconvert {
namespace fs = std::filesystem;

namespace {

constexpr int kPlanVersion = 1;
constexpr int kRecordVersion = 1;
constexpr int kIndexVersion = 1;
constexpr const char* kPlanFile = "plan.json";
constexpr const char* kIndexFile = "index.json";
constexpr const char* kRejectsFile = "rejects.jsonl";
constexpr const char* kRecordSuffix = ".record.json";

std::string ShardUrl(const PipelineOptions& options, uint64_t index) {
  char digits[16];
  std::snprintf(
      digits, sizeof(digits), "%06llu", static_cast<unsigned long long>(index));
  return options.prefix + "-" + digits +
         std::string(ShardFileExtension(options.format));
}

fs::path RecordPath(const fs::path& dir, const std::string& url) {
  return dir / (url + kRecordSuffix);
}

std::string Sha256Of(const std::string& text) { return Sha256Hex(text); }

std::string FileSha256(const fs::path& path, uint64_t* size) {
  RandomAccessFile file(path);
  *size = file.size();
  Sha256 hasher;
  std::vector<uint8_t> buffer(
      std::min<uint64_t>(std::max<uint64_t>(file.size(), 1), 4u << 20));
  for (uint64_t offset = 0; offset < file.size();) {
    const size_t n = static_cast<size_t>(
        std::min<uint64_t>(buffer.size(), file.size() - offset));
    file.ReadAt(offset, buffer.data(), n);
    hasher.Update(buffer.data(), n);
    offset += n;
  }
  return Sha256DigestHex(hasher.Finish());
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

nlohmann::json ByteOptionsJson(const SampleSource& source,
                               const PipelineOptions& options) {
  return {{"prefix", options.prefix},
          {"format", ShardFormatName(options.format)},
          {"flow_codec", FlowCodecName(options.flow_codec)},
          {"shard_samples", options.shard_samples},
          {"shard_bytes", options.shard_bytes},
          {"source", source.ByteOptions()},
          {"extra", options.extra_options},
          {"selection", options.selection_options}};
}

nlohmann::json RejectJson(const PlannedSample& planned,
                          const std::string& reason) {
  return {{"key", planned.key},
          {"dataset", planned.dataset},
          {"task", TaskKindName(planned.task)},
          {"source_paths", planned.source_paths},
          {"reason", reason}};
}

class ShardInProgress;

// One sample's pieces of a tar stream, in order, and the memory they point
// into: written by the write stage, then hashed and released by the hash
// stage.
struct HashJob {
  std::vector<ByteSpan> spans;
  std::vector<Bytes> copies;
  std::vector<ShardMember> members;
};

// A shard whose last sample the write stage has handled: the hash stage
// publishes it once it has hashed everything before.
struct CompletedShard {
  std::unique_ptr<ShardInProgress> file;
  const PlannedShard* shard = nullptr;
  uint64_t nsamples = 0;
  std::map<std::string, std::map<std::string, uint64_t>> counts;
  nlohmann::json rejects;
  uint64_t flow_bound_invalidated = 0;
};

// What the conversion filter hands to the write stage, and the write stage
// to the hash stage.
struct Item {
  uint64_t shard = 0;   // position in ShardPlan::shards
  uint64_t sample = 0;  // sample index
  std::optional<Sample> sample_data;
  std::vector<ShardMember> members;     // tar only
  std::string error;                    // non-empty: rejected
  uint64_t flow_bound_invalidated = 0;  // the sample's JSON count
  std::exception_ptr data_error;        // the original data error (kFail)
  // Set by the write stage: the tar bytes it wrote for this item and the
  // shard whose hash takes them (null when it wrote none: HDF5, or a
  // rejected sample), and the shard this item completed, if any.
  ShardInProgress* hashed_into = nullptr;
  HashJob hash;
  std::optional<CompletedShard> completed;
};

// The shard being written by the serial output stage.
class ShardInProgress {
 public:
  ShardInProgress(const fs::path& dir,
                  const PlannedShard& shard,
                  const PipelineOptions& options)
      : dir_(dir),
        shard_(shard),
        format_(options.format),
        path_(dir / shard.url) {
    if (format_ == ShardFormat::kTar) {
      file_ = std::make_unique<AtomicFileWriter>(path_);
      // The tar writer's pieces are collected and written (TakeWritten),
      // then hashed by the hash stage. Member data is referenced (the
      // item's hash job owns it); headers, padding and the end marker are
      // small and copied.
      tar_ = std::make_unique<TarWriter>([this](ByteSpan bytes) {
        if (bytes.size() <= kCopyBelow) {
          copies_.emplace_back(bytes.begin(), bytes.end());
          pending_.emplace_back(copies_.back().data(), copies_.back().size());
        } else {
          pending_.push_back(bytes);
        }
      });
    } else {
      temp_ = TempPathFor(path_);
      hdf5_ = std::make_unique<Hdf5ShardWriter>(temp_);
    }
  }

  ~ShardInProgress() {
    if (!published_ && !temp_.empty()) {
      hdf5_.reset();
      std::error_code ignored;
      fs::remove(temp_, ignored);
    }
  }

  // Appends one converted sample (the write stage). Tar: its members move
  // to item.hash with the bytes written, for Hash. SampleError when the
  // HDF5 writer refuses it.
  void Add(Item& item) {
    if (tar_) {
      for (const ShardMember& m : item.members) {
        const ByteSpan pieces[] = {m.data, m.tail_bytes()};
        tar_->AddMember(m.name, pieces);
      }
      item.hash = TakeWritten(std::move(item.members));
      item.hashed_into = this;
    } else {
      hdf5_->Add(*item.sample_data);
    }
  }

  // Ends the tar stream (the write stage, after the shard's last sample):
  // the end marker's bytes go to `item` for Hash like a sample's.
  void FinishWriting(Item& item) {
    if (!tar_) return;
    tar_->Finish();
    HashJob end = TakeWritten();
    item.hash.spans.insert(
        item.hash.spans.end(), end.spans.begin(), end.spans.end());
    for (Bytes& copy : end.copies) item.hash.copies.push_back(std::move(copy));
    item.hashed_into = this;
  }

  // Hashes what the write stage wrote (the hash stage: serial, in order,
  // alone in touching the hasher while the write stage goes on with the
  // file).
  void Hash(const HashJob& job) {
    for (const ByteSpan& span : job.spans) {
      hasher_.Update(span.data(), span.size());
    }
  }

  // Publishes the shard once written and hashed; returns (sha256, bytes).
  std::pair<std::string, uint64_t> Publish() {
    if (tar_) {
      const uint64_t bytes = tar_->bytes_written();
      file_->Publish();
      published_ = true;
      return {Sha256DigestHex(hasher_.Finish()), bytes};
    }
    hdf5_->Close();
    hdf5_.reset();
    uint64_t bytes = 0;
    const std::string sha = FileSha256(temp_, &bytes);
    FsyncFile(temp_);
    if (std::rename(temp_.c_str(), path_.c_str()) != 0) {
      throw IoError(path_,
                    "rename from " + temp_.filename().string() + " failed");
    }
    published_ = true;
    FsyncDirectory(dir_);
    return {sha, bytes};
  }

 private:
  // Writes the collected pieces and returns them with their owners
  // (`members`, copies_) for the hash stage.
  HashJob TakeWritten(std::vector<ShardMember> members = {}) {
    for (const ByteSpan& bytes : pending_) file_->Write(bytes);
    return {std::exchange(pending_, {}),
            std::exchange(copies_, {}),
            std::move(members)};
  }

  // Pieces up to this size are copied rather than referenced (tar headers
  // and padding are 512 bytes, the end marker 1024).
  static constexpr size_t kCopyBelow = 4096;

  fs::path dir_;
  PlannedShard shard_;
  ShardFormat format_;
  fs::path path_;
  Sha256 hasher_;                  // the hash stage's alone
  std::vector<ByteSpan> pending_;  // pieces of the tar stream, in order
  std::vector<Bytes> copies_;      // owners of the copied pieces
  std::unique_ptr<AtomicFileWriter> file_;
  std::unique_ptr<TarWriter> tar_;
  fs::path temp_;
  std::unique_ptr<Hdf5ShardWriter> hdf5_;
  bool published_ = false;
};

// Verifies a published shard against its record and the plan.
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

// True for names this pipeline writes for `prefix` (shards of either format,
// their records), used to remove files that are not in the current plan.
bool IsOwnShardName(const std::string& name, const std::string& prefix) {
  // PREFIX-DDDDDD.(tar|h5)[.record.json]
  if (name.size() < prefix.size() + 8 ||
      name.compare(0, prefix.size(), prefix) != 0 ||
      name[prefix.size()] != '-') {
    return false;
  }
  for (size_t i = prefix.size() + 1; i < prefix.size() + 7; ++i) {
    if (name[i] < '0' || name[i] > '9') return false;
  }
  std::string rest = name.substr(prefix.size() + 7);
  if (rest.ends_with(kRecordSuffix)) {
    rest.resize(rest.size() - std::string_view(kRecordSuffix).size());
  }
  return rest == ".tar" || rest == ".h5";
}

// What the folder holds from earlier runs, as its own records say.
struct EarlierOutput {
  std::optional<nlohmann::json> plan;
  std::optional<nlohmann::json> index;
  // Shard urls that plan.json or index.json list, and their records.
  std::set<std::string> listed;

  bool ours() const { return plan.has_value() || index.has_value(); }
};

// A name inside the folder (no separator, not "." or ".."): a crafted
// plan.json must not make the pipeline remove files elsewhere.
bool IsPlainFileName(const std::string& name) {
  return !name.empty() && name != "." && name != ".." &&
         name.find('/') == std::string::npos &&
         name.find('\0') == std::string::npos;
}

// The JSON document at `path`, nullopt when absent; FolderConflict naming it
// when it is there but `urls_of` (which lists the shard urls of a document
// panconvert wrote, and throws for anything else) refuses it.
std::optional<nlohmann::json> ReadOwnDocument(
    const fs::path& path,
    const std::function<std::vector<std::string>(const nlohmann::json&)>&
        urls_of,
    std::set<std::string>* listed) {
  std::error_code error;
  const fs::file_status status = fs::symlink_status(path, error);
  if (!fs::exists(status)) return std::nullopt;
  if (!fs::is_regular_file(status)) ThrowForeignFile(path, "not a file");
  const auto text = ReadTextIfPresent(path);
  try {
    if (!text) throw std::runtime_error("unreadable");
    nlohmann::json doc = nlohmann::json::parse(*text);
    if (!doc.at("options").is_object()) {
      throw std::runtime_error("options is not an object");
    }
    for (const std::string& url : urls_of(doc)) {
      if (!IsPlainFileName(url)) continue;
      listed->insert(url);
      listed->insert(url + kRecordSuffix);
    }
    return doc;
  } catch (const std::exception& e) {
    ThrowForeignFile(path, std::string("not a panconvert record: ") + e.what());
  }
}

EarlierOutput ReadEarlierOutput(const fs::path& dir) {
  EarlierOutput earlier;
  const auto urls = [](const nlohmann::json& list) {
    std::vector<std::string> out;
    for (const nlohmann::json& shard : list) {
      out.push_back(shard.at("url").get<std::string>());
    }
    return out;
  };
  earlier.plan = ReadOwnDocument(
      dir / kPlanFile,
      [&](const nlohmann::json& doc) {
        doc.at("plan_version").get<int>();
        return urls(doc.at("shards"));
      },
      &earlier.listed);
  earlier.index = ReadOwnDocument(
      dir / kIndexFile,
      [&](const nlohmann::json& doc) {
        if (doc.at("__kind__") != "wids-shard-index-v1") {
          throw std::runtime_error("__kind__ is not wids-shard-index-v1");
        }
        doc.at("index_version").get<int>();
        return urls(doc.at("shardlist"));
      },
      &earlier.listed);
  return earlier;
}

// Throws FolderConflict naming both identities when the folder holds
// another conversion (unless take_over).
void CheckSameConversion(const fs::path& dir,
                         const EarlierOutput& earlier,
                         const ShardPlan& plan,
                         const PipelineOptions& options) {
  if (!earlier.ours() || options.take_over) return;
  const nlohmann::json& doc = earlier.plan ? *earlier.plan : *earlier.index;
  nlohmann::json held_datasets;
  if (earlier.plan) {
    held_datasets = doc.value("datasets", nlohmann::json());
  } else if (doc.contains("datasets") && doc.at("datasets").is_object()) {
    held_datasets = nlohmann::json::array();
    for (const auto& [name, totals] : doc.at("datasets").items()) {
      held_datasets.push_back(name);
    }
  }
  nlohmann::json held = FolderIdentity(doc.at("options"), held_datasets);
  nlohmann::json asked =
      FolderIdentity(plan.json.at("options"), plan.json.at("datasets"));
  if (held_datasets.is_null()) {  // a plan that did not record them
    held.erase("datasets");
    asked.erase("datasets");
  }
  const std::string difference = DescribeDifference(held, asked);
  if (!difference.empty()) {
    throw FolderConflict(
        dir.string() + " holds the output of another conversion: " +
        difference + "; use another --out, or --force to replace it");
  }
}

// Throws FolderConflict naming the first of `names` that exists in `dir` but
// is not listed by the folder's records.
void CheckNothingForeignInTheWay(const fs::path& dir,
                                 const EarlierOutput& earlier,
                                 const std::set<std::string>& names) {
  for (const std::string& name : names) {
    std::error_code error;
    if (fs::exists(fs::symlink_status(dir / name, error)) &&
        !earlier.listed.count(name)) {
      ThrowForeignFile(dir / name,
                       "no plan.json or index.json of this folder lists it");
    }
  }
}

// Removes the files `earlier` lists that `planned` does not, and our stale
// temporary files: only those of `only_temps_of` when set (a split worker:
// the others may be writing theirs), else every ".NAME.tmp-PID" of a name
// this folder's pipeline writes.
void RemoveStaleFiles(const fs::path& dir,
                      const EarlierOutput& earlier,
                      const std::set<std::string>& planned,
                      const std::set<std::string>* only_temps_of,
                      const std::string& prefix) {
  for (const std::string& name : earlier.listed) {
    std::error_code error;
    const fs::file_status status = fs::symlink_status(dir / name, error);
    if (!planned.count(name) &&
        (fs::is_regular_file(status) || fs::is_symlink(status))) {
      RemoveFileDurably(dir / name);
    }
  }
  const auto own_temp = [&](const std::string& name) {
    const std::optional<std::string> target = TempFileTarget(name);
    if (!target) return false;
    if (only_temps_of != nullptr) return only_temps_of->count(*target) > 0;
    return *target == kIndexFile || *target == kPlanFile ||
           *target == kRejectsFile || planned.count(*target) > 0 ||
           earlier.listed.count(*target) > 0 || IsOwnShardName(*target, prefix);
  };
  std::vector<fs::path> stale;
  std::error_code error;
  for (const auto& entry : fs::directory_iterator(dir, error)) {
    if (own_temp(entry.path().filename().string())) {
      stale.push_back(entry.path());
    }
  }
  if (error)
    throw IoError(dir, "cannot list the output folder: " + error.message());
  for (const fs::path& path : stale) RemoveFileDurably(path);
}

}  // namespace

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

ShardPlan PlanShards(const SampleSource& source,
                     const PipelineOptions& options) {
  const std::string problem = options.Check();
  if (!problem.empty())
    throw std::invalid_argument("pipeline options: " + problem);
  ShardPlan plan;
  const size_t n = source.NumSamples();
  std::unordered_set<std::string> keys;
  Sha256 all_keys;
  Sha256 shard_keys;
  nlohmann::json shards = nlohmann::json::array();
  std::string group;
  uint64_t shard_bytes = 0;
  std::set<std::string> datasets;
  auto close_shard = [&] {
    PlannedShard& s = plan.shards.back();
    shards.push_back({{"index", s.index},
                      {"url", s.url},
                      {"first", s.first},
                      {"count", s.count},
                      {"keys_sha256", Sha256DigestHex(shard_keys.Finish())}});
  };
  for (size_t i = 0; i < n; ++i) {
    const PlannedSample planned = source.Describe(i);
    if (!IsValidSampleKey(planned.key)) {
      throw std::invalid_argument("sample " + std::to_string(i) + ": key '" +
                                  planned.key +
                                  "' is not 1-90 characters of [a-z0-9_]");
    }
    if (!keys.insert(planned.key).second) {
      throw std::invalid_argument("sample key '" + planned.key +
                                  "' appears twice");
    }
    const bool full =
        !plan.shards.empty() &&
        (plan.shards.back().count >= options.shard_samples ||
         (options.shard_bytes > 0 &&
          shard_bytes + planned.estimated_bytes > options.shard_bytes) ||
         planned.group != group);
    if (plan.shards.empty() || full) {
      if (!plan.shards.empty()) close_shard();
      PlannedShard shard;
      shard.index = plan.shards.size();
      shard.url = ShardUrl(options, shard.index);
      shard.first = i;
      plan.shards.push_back(shard);
      group = planned.group;
      shard_bytes = 0;
    }
    ++plan.shards.back().count;
    datasets.insert(planned.dataset);
    shard_bytes += planned.estimated_bytes;
    shard_keys.Update(planned.key);
    shard_keys.Update("\n");
    all_keys.Update(planned.key);
    all_keys.Update("\n");
  }
  if (!plan.shards.empty()) close_shard();
  plan.json = {{"plan_version", kPlanVersion},
               {"options", ByteOptionsJson(source, options)},
               {"versions", ShardLibraryVersions()},
               {"datasets", datasets},
               {"num_samples", n},
               {"keys_sha256", Sha256DigestHex(all_keys.Finish())},
               {"shards", shards}};
  plan.text = plan.json.dump(1) + "\n";
  plan.sha256 = Sha256Of(plan.text);
  return plan;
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

PipelineSummary RunShardPipeline(const SampleSource& source,
                                 const PipelineOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const ShardPlan plan = PlanShards(source, options);
  const fs::path& dir = options.out_dir;
  using IndexStep = PipelineOptions::IndexStep;
  // A split worker shares the folder with the other workers; everyone else
  // (the index step too) has it alone.
  const bool split = static_cast<bool>(options.owns_shard) ||
                     options.index_step == IndexStep::kOnly;
  const OutputFolderLock lock(dir,
                              options.owns_shard
                                  ? OutputFolderLock::Mode::kShared
                                  : OutputFolderLock::Mode::kExclusive);
  PipelineSummary summary;
  summary.planned_samples = source.NumSamples();
  summary.shards = plan.shards.size();

  summary.plan_sha256 = plan.sha256;
  const auto owns = [&](size_t s) {
    return options.index_step != IndexStep::kOnly &&
           (!options.owns_shard || options.owns_shard(plan.shards[s].index));
  };
  const auto cancelled = [&] {
    return options.cancelled && options.cancelled();
  };
  uint64_t shards_handled = 0;  // kept or written by this process
  for (size_t s = 0; s < plan.shards.size(); ++s) shards_handled += owns(s);

  // 1. What the folder holds: only another conversion's output (refused) or
  // files no record lists in the way (never touched) stop the run here.
  const EarlierOutput earlier = ReadEarlierOutput(dir);
  CheckSameConversion(dir, earlier, plan, options);
  std::set<std::string> planned_names;
  std::set<std::string> owned_names;
  for (size_t s = 0; s < plan.shards.size(); ++s) {
    planned_names.insert(plan.shards[s].url);
    planned_names.insert(plan.shards[s].url + kRecordSuffix);
    if (owns(s)) {
      owned_names.insert(plan.shards[s].url);
      owned_names.insert(plan.shards[s].url + kRecordSuffix);
    }
  }
  CheckNothingForeignInTheWay(dir, earlier, owned_names);
  if (options.index_step != IndexStep::kSkip && !earlier.ours()) {
    CheckNothingForeignInTheWay(dir, earlier, {kRejectsFile});
  }

  // 2. Which shards survive from an earlier run.
  const bool same_plan =
      earlier.plan && ReadTextIfPresent(dir / kPlanFile) == plan.text;
  std::vector<bool> keep(plan.shards.size(), false);
  uint64_t verified = 0;
  if (options.index_step == IndexStep::kOnly) {
    std::string missing;
    size_t num_missing = 0;
    for (size_t s = 0; s < plan.shards.size(); ++s) {
      if (cancelled()) throw PipelineCancelled(0, plan.shards.size());
      keep[s] = same_plan && ShardVerifies(dir, plan.shards[s], plan.sha256);
      if (!keep[s] && num_missing++ < 8) {
        missing += (missing.empty() ? "" : ", ") + plan.shards[s].url;
      }
    }
    if (num_missing > 0) {
      throw IoError(dir,
                    std::to_string(num_missing) + " of " +
                        std::to_string(plan.shards.size()) +
                        " planned shards are not published or do not "
                        "verify (" +
                        missing + (num_missing > 8 ? ", ..." : "") +
                        "); run the missing workers first");
    }
  } else if (same_plan && !options.force) {
    for (size_t s = 0; s < plan.shards.size(); ++s) {
      if (cancelled()) throw PipelineCancelled(verified, shards_handled);
      if (owns(s)) {
        keep[s] = ShardVerifies(dir, plan.shards[s], plan.sha256);
        verified += keep[s];
      }
    }
  }
  if (cancelled()) throw PipelineCancelled(verified, shards_handled);
  // 3. Invalidate the index before anything changes; remove what the earlier
  // records list and this plan does not (before the plan that lists them is
  // replaced, so a crash in between orphans nothing) and stale temporary
  // files; then the plan; then the shards to rewrite.
  // A split worker writes the plan only when it differs (identical bytes from
  // every worker) and removes only its own shards' temp files; the index
  // step runs after every worker, so all temp files are stale then.
  if (options.index_step != IndexStep::kOnly) {
    RemoveFileDurably(dir / kIndexFile);
  }
  RemoveStaleFiles(
      dir,
      earlier,
      planned_names,
      split && options.index_step != IndexStep::kOnly ? &owned_names : nullptr,
      options.prefix);
  if (!same_plan) WriteTextAtomically(dir / kPlanFile, plan.text);
  std::vector<size_t> to_write;
  for (size_t s = 0; s < plan.shards.size(); ++s) {
    if (keep[s]) {
      ++summary.shards_kept;
      continue;
    }
    if (!owns(s)) continue;
    to_write.push_back(s);
    RemoveFileDurably(RecordPath(dir, plan.shards[s].url));
    RemoveFileDurably(dir / plan.shards[s].url);
  }

  // 4. Convert and write, in plan order, converting in parallel.
  std::vector<std::pair<uint64_t, uint64_t>> work;  // (shard position, sample)
  for (size_t s : to_write) {
    for (uint64_t i = 0; i < plan.shards[s].count; ++i) {
      work.emplace_back(s, plan.shards[s].first + i);
    }
  }
  uint64_t done = 0;
  uint64_t total = 0;
  for (size_t s = 0; s < plan.shards.size(); ++s) {
    if (!owns(s) && !keep[s]) continue;
    total += plan.shards[s].count;
    if (keep[s]) done += plan.shards[s].count;
  }
  if ((options.progress && !options.progress({done, total, 0})) ||
      cancelled()) {
    throw PipelineCancelled(summary.shards_kept, shards_handled);
  }
  // Set once the run is to stop: the input stage feeds nothing more, the
  // other stages pass the items in flight through untouched, and the shards
  // completed before are still published.
  std::atomic<bool> stopping{false};
  std::atomic<uint64_t> published{0};
  // Tokens are raw pointers into `items` (owned here, so nothing leaks when
  // the pipeline is cancelled by an exception).
  std::vector<Item> items(work.size());
  // The shard being published, if any. Its destructor waits for the
  // publication when an exception unwinds this function (it refers to
  // `dir` and `plan`, which outlive it).
  std::future<void> publishing;
  std::unique_ptr<ShardInProgress> open;
  nlohmann::json rejects = nlohmann::json::array();
  std::map<std::string, std::map<std::string, uint64_t>> counts;
  uint64_t written_in_shard = 0;
  uint64_t bound_invalidated_in_shard = 0;
  size_t next = 0;
  const int threads = options.threads > 0
                          ? options.threads
                          : tbb::this_task_arena::max_concurrency();
  tbb::task_arena arena(threads);
  arena.execute([&] {
    tbb::parallel_pipeline(
        static_cast<size_t>(2 * threads + 1),
        tbb::make_filter<void, Item*>(tbb::filter_mode::serial_in_order,
                                      [&](tbb::flow_control& control) -> Item* {
                                        if (!stopping && cancelled()) {
                                          stopping = true;
                                        }
                                        if (next >= work.size() || stopping) {
                                          control.stop();
                                          return nullptr;
                                        }
                                        Item* item = &items[next];
                                        item->shard = work[next].first;
                                        item->sample = work[next].second;
                                        ++next;
                                        return item;
                                      }) &
            tbb::make_filter<Item*, Item*>(
                tbb::filter_mode::parallel,
                [&](Item* item) {
                  if (stopping) return item;
                  try {
                    Sample sample = source.Convert(item->sample);
                    const std::string expected =
                        source.Describe(item->sample).key;
                    if (sample.key != expected) {
                      throw SampleError("converted sample has key '" +
                                        sample.key + "', planned '" + expected +
                                        "'");
                    }
                    item->flow_bound_invalidated = sample.meta.value(
                        "flow_bound_invalidated", uint64_t{0});
                    if (options.format == ShardFormat::kTar) {
                      item->members = EncodeSampleMembers(std::move(sample),
                                                          options.flow_codec);
                    } else {
                      item->sample_data = std::move(sample);
                    }
                  } catch (const FileError& e) {
                    item->error = e.what();
                    item->data_error = std::current_exception();
                  } catch (const SampleError& e) {
                    item->error = e.what();
                    item->data_error = std::current_exception();
                  }
                  return item;
                }) &
            // The write stage: the shard's bytes go to its file in plan
            // order. Then the hash stage (serial too, so in order) hashes
            // them: the two run at once on different items, so a sample
            // costs the longer of the two, not their sum. (A hashing thread
            // of its own was one busy thread more than --threads, which the
            // pipeline's threads waited for when it fell behind;
            // docs/benchmarks.md, ninth round.)
            tbb::make_filter<Item*, Item*>(
                tbb::filter_mode::serial_in_order,
                [&](Item* item) {
                  if (stopping) return item;
                  const PlannedShard& shard = plan.shards[item->shard];
                  if (!open) {
                    open =
                        std::make_unique<ShardInProgress>(dir, shard, options);
                    rejects = nlohmann::json::array();
                    counts.clear();
                    written_in_shard = 0;
                    bound_invalidated_in_shard = 0;
                  }
                  const PlannedSample planned = source.Describe(item->sample);
                  if (item->error.empty()) {
                    try {
                      open->Add(*item);
                    } catch (const SampleError& e) {
                      item->error = e.what();
                      item->data_error = std::current_exception();
                    }
                  }
                  if (!item->error.empty()) {
                    if (options.on_error == OnError::kFail) {
                      // A data error (exit code 2) that names the file, or
                      // the sample when no file is to blame.
                      try {
                        std::rethrow_exception(item->data_error);
                      } catch (const SampleError& e) {
                        throw FileError(planned.source_paths.empty()
                                            ? fs::path(planned.key)
                                            : fs::path(planned.source_paths[0]),
                                        std::string("sample '") + planned.key +
                                            "': " + e.what());
                      }
                    }
                    rejects.push_back(RejectJson(planned, item->error));
                    ++summary.rejected_samples;
                  } else {
                    ++counts[planned.dataset]
                            [std::string(TaskKindName(planned.task))];
                    ++written_in_shard;
                    ++summary.written_samples;
                    bound_invalidated_in_shard += item->flow_bound_invalidated;
                  }
                  // Release the sample's memory, except the bytes the hash
                  // stage still reads.
                  item->sample_data.reset();
                  item->members.clear();
                  item->error.clear();
                  item->data_error = nullptr;
                  if (options.progress &&
                      !options.progress(
                          {++done, total, summary.rejected_samples})) {
                    stopping = true;
                  }
                  if (written_in_shard + rejects.size() == shard.count) {
                    open->FinishWriting(*item);
                    item->completed =
                        CompletedShard{std::move(open),
                                       &shard,
                                       written_in_shard,
                                       std::move(counts),
                                       std::move(rejects),
                                       bound_invalidated_in_shard};
                    open.reset();
                    ++summary.shards_written;
                  }
                  return item;
                }) &
            tbb::make_filter<Item*, void>(
                tbb::filter_mode::serial_in_order, [&](Item* item) {
                  if (item->hashed_into != nullptr) {
                    item->hashed_into->Hash(item->hash);
                  }
                  item->hash = HashJob();
                  item->hashed_into = nullptr;
                  if (!item->completed) return;
                  CompletedShard completed = std::move(*item->completed);
                  item->completed.reset();
                  // The shard is published (fsync, rename, folder fsync,
                  // then its record) on another thread while the next shard
                  // is written; one at a time, so a record still never
                  // exists before its shard is durable. Waiting for the disk
                  // here stalled the whole pipeline once per shard.
                  if (publishing.valid()) publishing.get();
                  publishing = std::async(
                      std::launch::async,
                      [&dir,
                       &plan,
                       &published,
                       completed = std::move(completed)]() {
                        const PlannedShard& shard = *completed.shard;
                        const auto [sha, bytes] = completed.file->Publish();
                        const nlohmann::json record = {
                            {"record_version", kRecordVersion},
                            {"plan_sha256", plan.sha256},
                            {"shard", shard.index},
                            {"url", shard.url},
                            {"first", shard.first},
                            {"count", shard.count},
                            {"bytes", bytes},
                            {"sha256", sha},
                            {"nsamples", completed.nsamples},
                            {"samples", completed.counts},
                            {"rejects", completed.rejects},
                            {"flow_bound_invalidated",
                             completed.flow_bound_invalidated}};
                        WriteTextAtomically(RecordPath(dir, shard.url),
                                            record.dump(1) + "\n");
                        ++published;
                      });
                }));
  });
  if (publishing.valid()) publishing.get();
  if (stopping) {
    open.reset();  // the shard being written, and its temporary file
    throw PipelineCancelled(summary.shards_kept + published, shards_handled);
  }

  if (options.index_step == IndexStep::kSkip) {
    summary.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
    return summary;
  }

  // 5. rejects.jsonl, then index.json, from the records on disk.
  nlohmann::json shardlist = nlohmann::json::array();
  struct DatasetTotals {
    uint64_t samples = 0;
    uint64_t rejects = 0;
    std::map<std::string, uint64_t> tasks;
  };
  std::map<std::string, DatasetTotals> totals;
  std::map<std::string, uint64_t> task_totals;
  std::string rejects_text;
  uint64_t num_samples = 0;
  uint64_t num_rejects = 0;
  uint64_t flow_bound_invalidated = 0;
  for (const PlannedShard& shard : plan.shards) {
    const fs::path record_path = RecordPath(dir, shard.url);
    const auto text = ReadTextIfPresent(record_path);
    if (!text)
      throw IoError(record_path, "shard record vanished during the run");
    nlohmann::json record;
    try {
      record = nlohmann::json::parse(*text);
    } catch (const nlohmann::json::exception& e) {
      throw IoError(record_path,
                    std::string("shard record does not parse: ") + e.what());
    }
    const uint64_t nsamples = record.at("nsamples").get<uint64_t>();
    shardlist.push_back({{"url", shard.url},
                         {"nsamples", nsamples},
                         {"filesize", record.at("bytes")},
                         {"bytes", record.at("bytes")},
                         {"sha256", record.at("sha256")}});
    num_samples += nsamples;
    if (keep[shard.index]) summary.kept_samples += nsamples;
    flow_bound_invalidated +=
        record.value("flow_bound_invalidated", uint64_t{0});
    for (const auto& [dataset, tasks] : record.at("samples").items()) {
      for (const auto& [task, n] : tasks.items()) {
        const uint64_t count = n.get<uint64_t>();
        totals[dataset].tasks[task] += count;
        totals[dataset].samples += count;
        task_totals[task] += count;
      }
    }
    for (const nlohmann::json& reject : record.at("rejects")) {
      rejects_text += reject.dump() + "\n";
      ++num_rejects;
      ++totals[reject.at("dataset").get<std::string>()].rejects;
    }
  }
  nlohmann::json datasets = nlohmann::json::object();
  for (const auto& [name, total] : totals) {
    datasets[name] = {{"samples", total.samples},
                      {"rejects", total.rejects},
                      {"tasks", total.tasks}};
  }
  WriteTextAtomically(dir / kRejectsFile, rejects_text);
  const nlohmann::json index = {
      {"__kind__", "wids-shard-index-v1"},
      {"wids_version", 1},
      {"index_version", kIndexVersion},
      {"name", options.prefix},
      {"format", ShardFormatName(options.format)},
      {"shardlist", shardlist},
      {"num_samples", num_samples},
      {"num_rejects", num_rejects},
      {"num_planned", summary.planned_samples},
      {"flow_bound_invalidated", flow_bound_invalidated},
      {"datasets", datasets},
      {"tasks", task_totals},
      {"options", ByteOptionsJson(source, options)},
      {"versions", ShardLibraryVersions()},
      {"plan_sha256", plan.sha256},
      {"rejects", kRejectsFile},
      {"rejects_sha256", Sha256Of(rejects_text)}};
  summary.rejected_samples = num_rejects;
  summary.flow_bound_invalidated = flow_bound_invalidated;
  summary.index_path = dir / kIndexFile;
  WriteTextAtomically(summary.index_path, index.dump(1) + "\n");
  summary.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  return summary;
}

}  // namespace panconvert
