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

namespace {

using IndexStep = PipelineOptions::IndexStep;

// What one run carries from step to step: its inputs, which shards it
// handles and keeps, and the summary it fills.
struct PipelineRun {
  PipelineRun(const SampleSource& source_in,
              const PipelineOptions& options_in,
              const ShardPlan& plan_in)
      : source(source_in),
        options(options_in),
        plan(plan_in),
        dir(options_in.out_dir),
        keep(plan_in.shards.size(), false) {
    summary.planned_samples = source.NumSamples();
    summary.shards = plan.shards.size();
    summary.plan_sha256 = plan.sha256;
    for (size_t s = 0; s < plan.shards.size(); ++s) shards_handled += owns(s);
  }

  // A split worker shares the folder with the other workers; everyone else
  // (the index step too) has it alone.
  bool split() const {
    return static_cast<bool>(options.owns_shard) ||
           options.index_step == IndexStep::kOnly;
  }
  // Whether this process converts shard position `s` (when not kept).
  bool owns(size_t s) const {
    return options.index_step != IndexStep::kOnly &&
           (!options.owns_shard || options.owns_shard(plan.shards[s].index));
  }
  bool cancelled() const { return options.cancelled && options.cancelled(); }

  const SampleSource& source;
  const PipelineOptions& options;
  const ShardPlan& plan;
  const fs::path& dir;
  uint64_t shards_handled = 0;  // kept or written by this process
  bool same_plan = false;       // plan.json holds this plan's exact bytes
  std::vector<bool> keep;       // per shard position: kept from a run before
  PipelineSummary summary;
};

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

// Publishes a shard that is written and hashed, then its record (so a record
// never exists before its shard is durable).
void PublishShard(const fs::path& dir,
                  const ShardPlan& plan,
                  const CompletedShard& completed) {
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
      {"flow_bound_invalidated", completed.flow_bound_invalidated}};
  WriteTextAtomically(RecordPath(dir, shard.url), record.dump(1) + "\n");
}

// Converts and writes the shards to write, in plan order, converting in
// parallel: a TBB pipeline of four stages (feed, convert, write, hash and
// publish), each stage one method.
class ShardWriter {
 public:
  ShardWriter(PipelineRun& run, const std::vector<size_t>& to_write)
      : run_(run), options_(run.options), plan_(run.plan) {
    for (size_t s : to_write) {
      for (uint64_t i = 0; i < plan_.shards[s].count; ++i) {
        work_.emplace_back(s, plan_.shards[s].first + i);
      }
    }
    for (size_t s = 0; s < plan_.shards.size(); ++s) {
      if (!run.owns(s) && !run.keep[s]) continue;
      total_ += plan_.shards[s].count;
      if (run.keep[s]) done_ += plan_.shards[s].count;
    }
    items_.resize(work_.size());
  }

  // Runs the pipeline; PipelineCancelled when asked to stop, after the
  // shards completed before are published.
  void Run() {
    if ((options_.progress && !options_.progress({done_, total_, 0})) ||
        run_.cancelled()) {
      throw PipelineCancelled(run_.summary.shards_kept, run_.shards_handled);
    }
    const int threads = options_.threads > 0
                            ? options_.threads
                            : tbb::this_task_arena::max_concurrency();
    tbb::task_arena arena(threads);
    arena.execute([&] {
      tbb::parallel_pipeline(
          static_cast<size_t>(2 * threads + 1),
          tbb::make_filter<void, Item*>(
              tbb::filter_mode::serial_in_order,
              [this](tbb::flow_control& control) { return Feed(control); }) &
              tbb::make_filter<Item*, Item*>(tbb::filter_mode::parallel,
                                             [this](Item* item) {
                                               Convert(*item);
                                               return item;
                                             }) &
              // The write stage puts the shard's bytes into its file in plan
              // order; the hash stage (serial too, so in order) hashes them.
              // The two run at once on different items, so a sample costs
              // the longer of the two, not their sum, and no thread beyond
              // --threads is kept busy hashing.
              tbb::make_filter<Item*, Item*>(tbb::filter_mode::serial_in_order,
                                             [this](Item* item) {
                                               Write(*item);
                                               return item;
                                             }) &
              tbb::make_filter<Item*, void>(
                  tbb::filter_mode::serial_in_order,
                  [this](Item* item) { HashAndPublish(*item); }));
    });
    if (publishing_.valid()) publishing_.get();
    if (stopping_) {
      open_.reset();  // the shard being written, and its temporary file
      throw PipelineCancelled(run_.summary.shards_kept + published_,
                              run_.shards_handled);
    }
  }

 private:
  // The input stage: the next item of the work, or stop.
  Item* Feed(tbb::flow_control& control) {
    if (!stopping_ && run_.cancelled()) stopping_ = true;
    if (next_ >= work_.size() || stopping_) {
      control.stop();
      return nullptr;
    }
    Item* item = &items_[next_];
    item->shard = work_[next_].first;
    item->sample = work_[next_].second;
    ++next_;
    return item;
  }

  // The parallel stage: converts and encodes one sample; a data error makes
  // it a reject (item.error).
  void Convert(Item& item) const {
    if (stopping_) return;
    try {
      Sample sample = run_.source.Convert(item.sample);
      const std::string expected = run_.source.Describe(item.sample).key;
      if (sample.key != expected) {
        throw SampleError("converted sample has key '" + sample.key +
                          "', planned '" + expected + "'");
      }
      item.flow_bound_invalidated =
          sample.meta.value("flow_bound_invalidated", uint64_t{0});
      if (options_.format == ShardFormat::kTar) {
        item.members =
            EncodeSampleMembers(std::move(sample), options_.flow_codec);
      } else {
        item.sample_data = std::move(sample);
      }
    } catch (const FileError& e) {
      item.error = e.what();
      item.data_error = std::current_exception();
    } catch (const SampleError& e) {
      item.error = e.what();
      item.data_error = std::current_exception();
    }
  }

  // The write stage: appends the sample to its shard (opened by its first
  // sample), counts it or its reject, and hands a full shard on.
  void Write(Item& item) {
    if (stopping_) return;
    const PlannedShard& shard = plan_.shards[item.shard];
    if (!open_) {
      open_ = std::make_unique<ShardInProgress>(run_.dir, shard, options_);
      rejects_ = nlohmann::json::array();
      counts_.clear();
      written_in_shard_ = 0;
      bound_invalidated_in_shard_ = 0;
    }
    const PlannedSample planned = run_.source.Describe(item.sample);
    if (item.error.empty()) {
      try {
        open_->Add(item);
      } catch (const SampleError& e) {
        item.error = e.what();
        item.data_error = std::current_exception();
      }
    }
    Count(item, planned);
    // Release the sample's memory, except the bytes the hash stage still
    // reads.
    item.sample_data.reset();
    item.members.clear();
    item.error.clear();
    item.data_error = nullptr;
    if (options_.progress &&
        !options_.progress({++done_, total_, run_.summary.rejected_samples})) {
      stopping_ = true;
    }
    if (written_in_shard_ + rejects_.size() == shard.count) {
      open_->FinishWriting(item);
      item.completed = CompletedShard{std::move(open_),
                                      &shard,
                                      written_in_shard_,
                                      std::move(counts_),
                                      std::move(rejects_),
                                      bound_invalidated_in_shard_};
      open_.reset();
      ++run_.summary.shards_written;
    }
  }

  // Counts a written sample, or records its reject; with --on-error fail a
  // reject is a data error (exit code 2) that names the file, or the sample
  // when no file is to blame.
  void Count(const Item& item, const PlannedSample& planned) {
    if (item.error.empty()) {
      ++counts_[planned.dataset][std::string(TaskKindName(planned.task))];
      ++written_in_shard_;
      ++run_.summary.written_samples;
      bound_invalidated_in_shard_ += item.flow_bound_invalidated;
      return;
    }
    if (options_.on_error == OnError::kFail) {
      try {
        std::rethrow_exception(item.data_error);
      } catch (const SampleError& e) {
        throw FileError(
            planned.source_paths.empty() ? fs::path(planned.key)
                                         : fs::path(planned.source_paths[0]),
            std::string("sample '") + planned.key + "': " + e.what());
      }
    }
    rejects_.push_back(RejectJson(planned, item.error));
    ++run_.summary.rejected_samples;
  }

  // The hash stage: hashes what the write stage wrote; a completed shard is
  // then published on another thread while the next shard is written, one
  // at a time, so the pipeline does not wait for the disk once per shard.
  void HashAndPublish(Item& item) {
    if (item.hashed_into != nullptr) item.hashed_into->Hash(item.hash);
    item.hash = HashJob();
    item.hashed_into = nullptr;
    if (!item.completed) return;
    CompletedShard completed = std::move(*item.completed);
    item.completed.reset();
    if (publishing_.valid()) publishing_.get();
    publishing_ = std::async(std::launch::async,
                             [this, completed = std::move(completed)]() {
                               PublishShard(run_.dir, plan_, completed);
                               ++published_;
                             });
  }

  PipelineRun& run_;
  const PipelineOptions& options_;
  const ShardPlan& plan_;
  std::vector<std::pair<uint64_t, uint64_t>> work_;  // (shard position, sample)
  uint64_t done_ = 0;   // samples done of those this process handles
  uint64_t total_ = 0;  // samples this process handles
  // Set once the run is to stop: the input stage feeds nothing more, the
  // other stages pass the items in flight through untouched, and the shards
  // completed before are still published.
  std::atomic<bool> stopping_{false};
  std::atomic<uint64_t> published_{0};
  // Tokens are raw pointers into items_ (owned here, so nothing leaks when
  // the pipeline is cancelled by an exception).
  std::vector<Item> items_;
  // The shard being published, if any. Its destructor waits for the
  // publication when an exception unwinds the run (declared before open_,
  // so it waits after the shard being written is discarded, as the
  // members are destroyed in reverse order).
  std::future<void> publishing_;
  std::unique_ptr<ShardInProgress> open_;
  nlohmann::json rejects_ = nlohmann::json::array();
  std::map<std::string, std::map<std::string, uint64_t>> counts_;
  uint64_t written_in_shard_ = 0;
  uint64_t bound_invalidated_in_shard_ = 0;
  size_t next_ = 0;
};

// What the shard records say in sum: the index's shard list, totals per
// dataset and task, and the rejects in plan order.
struct RecordTotals {
  struct Dataset {
    uint64_t samples = 0;
    uint64_t rejects = 0;
    std::map<std::string, uint64_t> tasks;
  };
  nlohmann::json shardlist = nlohmann::json::array();
  std::map<std::string, Dataset> datasets;
  std::map<std::string, uint64_t> tasks;
  std::string rejects_text;
  uint64_t num_samples = 0;
  uint64_t num_rejects = 0;
  uint64_t flow_bound_invalidated = 0;
  uint64_t kept_samples = 0;  // in shards kept from an earlier run

  nlohmann::json DatasetsJson() const {
    nlohmann::json json = nlohmann::json::object();
    for (const auto& [name, total] : datasets) {
      json[name] = {{"samples", total.samples},
                    {"rejects", total.rejects},
                    {"tasks", total.tasks}};
    }
    return json;
  }
};

nlohmann::json ReadShardRecord(const fs::path& record_path) {
  const auto text = ReadTextIfPresent(record_path);
  if (!text) throw IoError(record_path, "shard record vanished during the run");
  try {
    return nlohmann::json::parse(*text);
  } catch (const nlohmann::json::exception& e) {
    throw IoError(record_path,
                  std::string("shard record does not parse: ") + e.what());
  }
}

RecordTotals SumShardRecords(const PipelineRun& run) {
  RecordTotals totals;
  for (const PlannedShard& shard : run.plan.shards) {
    const nlohmann::json record =
        ReadShardRecord(RecordPath(run.dir, shard.url));
    const uint64_t nsamples = record.at("nsamples").get<uint64_t>();
    totals.shardlist.push_back({{"url", shard.url},
                                {"nsamples", nsamples},
                                {"filesize", record.at("bytes")},
                                {"bytes", record.at("bytes")},
                                {"sha256", record.at("sha256")}});
    totals.num_samples += nsamples;
    if (run.keep[shard.index]) totals.kept_samples += nsamples;
    totals.flow_bound_invalidated +=
        record.value("flow_bound_invalidated", uint64_t{0});
    for (const auto& [dataset, tasks] : record.at("samples").items()) {
      for (const auto& [task, n] : tasks.items()) {
        const uint64_t count = n.get<uint64_t>();
        totals.datasets[dataset].tasks[task] += count;
        totals.datasets[dataset].samples += count;
        totals.tasks[task] += count;
      }
    }
    for (const nlohmann::json& reject : record.at("rejects")) {
      totals.rejects_text += reject.dump() + "\n";
      ++totals.num_rejects;
      ++totals.datasets[reject.at("dataset").get<std::string>()].rejects;
    }
  }
  return totals;
}

// Writes rejects.jsonl, then index.json, from the records on disk.
void WriteIndex(PipelineRun& run) {
  const RecordTotals totals = SumShardRecords(run);
  run.summary.kept_samples += totals.kept_samples;
  WriteTextAtomically(run.dir / kRejectsFile, totals.rejects_text);
  const nlohmann::json index = {
      {"__kind__", "wids-shard-index-v1"},
      {"wids_version", 1},
      {"index_version", kIndexVersion},
      {"name", run.options.prefix},
      {"format", ShardFormatName(run.options.format)},
      {"shardlist", totals.shardlist},
      {"num_samples", totals.num_samples},
      {"num_rejects", totals.num_rejects},
      {"num_planned", run.summary.planned_samples},
      {"flow_bound_invalidated", totals.flow_bound_invalidated},
      {"datasets", totals.DatasetsJson()},
      {"tasks", totals.tasks},
      {"options", ByteOptionsJson(run.source, run.options)},
      {"versions", ShardLibraryVersions()},
      {"plan_sha256", run.plan.sha256},
      {"rejects", kRejectsFile},
      {"rejects_sha256", Sha256Of(totals.rejects_text)}};
  run.summary.rejected_samples = totals.num_rejects;
  run.summary.flow_bound_invalidated = totals.flow_bound_invalidated;
  run.summary.index_path = run.dir / kIndexFile;
  WriteTextAtomically(run.summary.index_path, index.dump(1) + "\n");
}

}  // namespace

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
  ShardWriter(run, to_write).Run();
  if (options.index_step != IndexStep::kSkip) WriteIndex(run);
  run.summary.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  return run.summary;
}

}  // namespace panconvert
