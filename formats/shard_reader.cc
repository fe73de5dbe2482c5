#include "formats/shard_reader.h"

#include "core/sha256.h"
#include "core/text.h"
#include "formats/file_error.h"
#include "formats/hdf5_shard.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <utility>

namespace panconvert {
namespace fs = std::filesystem;

namespace {

// Histogram resolution of InspectReport's magnitude percentiles.
constexpr double kBinsPerPixel = 64.0;
constexpr double kMaxHistogramPixels = 2048.0;

// Subfolders of `dir` holding an index.json, sorted.
std::vector<fs::path> IndexedSubfolders(const fs::path& dir) {
  std::vector<fs::path> out;
  std::error_code error;
  for (const auto& entry : fs::directory_iterator(dir, error)) {
    if (entry.is_directory(error) &&
        fs::exists(entry.path() / "index.json", error)) {
      out.push_back(entry.path());
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

// A url or index path of a shard / corpus index: relative, no "..".
bool IsRelativeInside(const std::string& text) {
  const fs::path path(text);
  return !text.empty() && !path.is_absolute() &&
         std::none_of(path.begin(), path.end(), [](const fs::path& p) {
           return p == "..";
         });
}

nlohmann::json ReadJsonFile(const fs::path& file) {
  TextFile in = OpenTextFile(file);
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw FileError(file, std::string("does not parse as JSON: ") + e.what());
  }
}

// The dataset folders corpus.json lists (datasets[].index).
std::vector<fs::path> CorpusDatasetFolders(const fs::path& dir) {
  const fs::path file = dir / "corpus.json";
  const nlohmann::json doc = ReadJsonFile(file);
  if (!doc.is_object() || !doc.contains("datasets") ||
      !doc["datasets"].is_array()) {
    throw FileError(file, "not a corpus index (needs a datasets array)");
  }
  std::vector<fs::path> out;
  for (const nlohmann::json& item : doc["datasets"]) {
    const nlohmann::json* index =
        item.is_object() && item.contains("index") ? &item["index"] : nullptr;
    if (index == nullptr || !index->is_string() ||
        !IsRelativeInside(index->get<std::string>())) {
      throw FileError(file,
                      "dataset entry " + item.dump() +
                          " needs an index path relative to the corpus");
    }
    out.push_back(dir / fs::path(index->get<std::string>()).parent_path());
  }
  return out;
}

fs::path FolderOf(const fs::path& file) {
  return file.has_parent_path() ? file.parent_path() : fs::path(".");
}

bool IsShardFileName(const fs::path& path) {
  const std::string ext = path.extension().string();
  return ext == ".tar" || ext == ".h5" || ext == ".hdf5";
}

// "img0.png", "json", ...: dot-separated parts of [a-z0-9].
bool IsMemberExtension(const std::string& ext) {
  if (ext.empty() || ext.front() == '.' || ext.back() == '.') return false;
  for (size_t i = 0; i < ext.size(); ++i) {
    const char c = ext[i];
    const bool ok = (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
                    (c == '.' && ext[i - 1] != '.');
    if (!ok) return false;
  }
  return true;
}

}  // namespace

std::string_view ShardFormatName(ShardFormat format) {
  return format == ShardFormat::kTar ? "tar" : "hdf5";
}

ShardFormat ParseShardFormat(std::string_view name) {
  if (name == "tar" || name == "webdataset") return ShardFormat::kTar;
  if (name == "hdf5") return ShardFormat::kHdf5;
  throw std::invalid_argument("unknown shard format '" + std::string(name) +
                              "' (expected tar or hdf5)");
}

std::string_view ShardFileExtension(ShardFormat format) {
  return format == ShardFormat::kTar ? ".tar" : ".h5";
}

bool ShardReader::Contains(std::string_view key) const {
  const auto& k = keys();
  return std::find(k.begin(), k.end(), key) != k.end();
}

TarShardReader::TarShardReader(const fs::path& path) : file_(path) {
  std::string previous;
  for (const TarEntry& entry : IndexTar(file_)) {
    // Keys and extensions are what the writer produces (IsValidSampleKey,
    // [a-z0-9.] extensions), so nothing read from a hostile shard can name a
    // folder or carry bytes that are not plain ASCII into a path or report.
    std::string key, ext;
    if (!SplitMemberName(entry.name, &key, &ext) ||
        entry.name.find('/') != std::string::npos || !IsValidSampleKey(key) ||
        !IsMemberExtension(ext)) {
      throw FileError(path,
                      "tar member '" + QuotedTarName(entry.name) +
                          "' is not KEY.ext (a flat name; key of 1-90 "
                          "characters [a-z0-9_], extension of [a-z0-9.])");
    }
    if (key != previous) {
      if (members_.count(key)) {
        throw FileError(path,
                        "sample '" + key +
                            "': members are not consecutive (member '" +
                            entry.name + "' follows another key's members)");
      }
      keys_.push_back(key);
      previous = key;
    }
    members_[key].push_back(entry);
  }
}

const std::vector<TarEntry>& TarShardReader::Members(
    std::string_view key) const {
  const auto it = members_.find(std::string(key));
  if (it == members_.end()) {
    throw FileError(file_.path(), "no sample '" + std::string(key) + "'");
  }
  return it->second;
}

Bytes TarShardReader::ReadMember(const TarEntry& entry) const {
  return file_.ReadAt(entry.data_offset, static_cast<size_t>(entry.size));
}

std::map<std::string, Bytes> TarShardReader::ReadMembers(
    std::string_view key) const {
  std::map<std::string, Bytes> out;
  for (const TarEntry& entry : Members(key)) {
    std::string k, ext;
    SplitMemberName(entry.name, &k, &ext);
    out[ext] = ReadMember(entry);
  }
  return out;
}

Sample TarShardReader::GetSample(std::string_view key) const {
  return DecodeSampleMembers(std::string(key), ReadMembers(key), file_.path());
}

std::unique_ptr<ShardReader> OpenShard(const fs::path& path) {
  const std::string ext = path.extension().string();
  if (ext == ".tar") return std::make_unique<TarShardReader>(path);
  if (ext == ".h5" || ext == ".hdf5") return OpenHdf5Shard(path);
  throw FileError(path, "not a shard (expected .tar or .h5)");
}

ShardIndex ReadShardIndex(const fs::path& path) {
  const fs::path file = fs::is_directory(path) ? path / "index.json" : path;
  ShardIndex index;
  index.dir = file.parent_path();
  index.json = ReadJsonFile(file);
  if (!index.json.is_object() || !index.json.contains("wids_version") ||
      !index.json.contains("shardlist") ||
      !index.json["shardlist"].is_array()) {
    throw FileError(
        file, "not a shard index (needs wids_version and a shardlist array)");
  }
  for (const nlohmann::json& item : index.json["shardlist"]) {
    ShardIndexEntry entry;
    try {
      entry.url = item.at("url").get<std::string>();
      entry.nsamples = item.at("nsamples").get<uint64_t>();
      if (item.contains("bytes")) entry.bytes = item["bytes"].get<uint64_t>();
      if (item.contains("sha256"))
        entry.sha256 = item["sha256"].get<std::string>();
    } catch (const nlohmann::json::exception& e) {
      throw FileError(
          file,
          std::string("bad shardlist entry ") + item.dump() + ": " + e.what());
    }
    if (!IsRelativeInside(entry.url)) {
      throw FileError(file,
                      "shard url '" + entry.url +
                          "' must be a relative path inside the folder");
    }
    index.num_samples += entry.nsamples;
    index.shards.push_back(entry);
  }
  return index;
}

ShardTarget ResolveShardTarget(const fs::path& path) {
  std::error_code error;
  const fs::file_status status = fs::status(path, error);
  if (status.type() == fs::file_type::not_found) {
    throw FileError(path, "no such file or folder");
  }
  if (error) throw FileError(path, "cannot be read: " + error.message());
  ShardTarget target;
  if (fs::is_regular_file(status)) {
    const fs::path name = path.filename();
    if (name == "index.json") {
      target.kind = ShardTargetKind::kDataset;
      target.path = FolderOf(path);
      target.datasets = {target.path};
    } else if (name == "corpus.json") {
      target.kind = ShardTargetKind::kCorpus;
      target.path = FolderOf(path);
      target.datasets = CorpusDatasetFolders(target.path);
    } else if (IsShardFileName(path)) {
      target.kind = ShardTargetKind::kShardFile;
      target.path = path;
    } else {
      throw FileError(path,
                      "not a shard file (.tar, .h5), index.json or "
                      "corpus.json");
    }
    return target;
  }
  if (!fs::is_directory(status)) {
    throw FileError(path, "neither a regular file nor a folder");
  }
  target.path = path;
  if (fs::exists(path / "index.json", error)) {
    target.kind = ShardTargetKind::kDataset;
    target.datasets = {path};
  } else if (fs::exists(path / "corpus.json", error)) {
    target.kind = ShardTargetKind::kCorpus;
    target.datasets = CorpusDatasetFolders(path);
  } else {
    target.kind = ShardTargetKind::kCorpus;
    target.datasets = IndexedSubfolders(path);
    if (target.datasets.empty()) {
      throw FileError(path,
                      "not a shard folder: holds no index.json, no "
                      "corpus.json and no DIR/<dataset>/index.json");
    }
  }
  return target;
}

std::vector<std::unique_ptr<ShardReader>> OpenShards(
    const ShardTarget& target) {
  std::vector<std::unique_ptr<ShardReader>> out;
  if (target.kind == ShardTargetKind::kShardFile) {
    out.push_back(OpenShard(target.path));
    return out;
  }
  for (const fs::path& folder : target.datasets) {
    const ShardIndex index = ReadShardIndex(folder);
    for (const ShardIndexEntry& entry : index.shards) {
      out.push_back(OpenShard(index.dir / entry.url));
    }
  }
  return out;
}

ShardDataset::ShardDataset(const fs::path& path)
    : index_(ReadShardIndex(path)) {
  for (const ShardIndexEntry& entry : index_.shards) {
    shards_.push_back(OpenShard(index_.dir / entry.url));
    for (const std::string& key : shards_.back()->keys()) {
      if (!shard_of_key_.emplace(key, shards_.size() - 1).second) {
        throw FileError(
            index_.dir / entry.url,
            "sample '" + key + "' also appears in an earlier shard");
      }
      keys_.push_back(key);
    }
  }
}

bool ShardDataset::Contains(std::string_view key) const {
  return shard_of_key_.count(std::string(key)) > 0;
}

Sample ShardDataset::GetSample(std::string_view key) const {
  const auto it = shard_of_key_.find(std::string(key));
  if (it == shard_of_key_.end()) {
    throw FileError(index_.dir,
                    "no sample '" + std::string(key) + "' in these shards");
  }
  return shards_[it->second]->GetSample(key);
}

bool VerifyReport::ok() const {
  return index_error.empty() &&
         std::all_of(shards.begin(), shards.end(), [](const ShardCheck& c) {
           return c.ok;
         });
}

nlohmann::json VerifyReport::ToJson() const {
  nlohmann::json doc;
  doc["ok"] = ok();
  doc["dir"] = dir.string();
  if (!index_error.empty()) doc["index_error"] = index_error;
  doc["shards"] = nlohmann::json::array();
  uint64_t bad = 0;
  for (const ShardCheck& check : shards) {
    nlohmann::json item = {{"url", check.url}, {"ok", check.ok}};
    if (!check.ok) {
      item["reason"] = check.reason;
      ++bad;
    }
    doc["shards"].push_back(item);
  }
  doc["bad"] = bad;
  return doc;
}

namespace {

// Checks one shard file against its index entry (size, sha256, sample count)
// or, without one, that it parses.
ShardCheck CheckShard(const fs::path& file,
                      const ShardIndexEntry* entry,
                      bool structure) {
  ShardCheck check;
  check.url = entry ? entry->url : file.filename().string();
  try {
    if (!fs::exists(file)) throw FileError(file, "missing");
    if (entry != nullptr) {
      uint64_t size = 0;
      const std::string sha = FileSha256(file, &size);
      if (entry->sha256.empty())
        throw FileError(file, "index.json has no sha256 for this shard");
      if (size != entry->bytes) {
        throw FileError(
            file,
            "size " + std::to_string(size) + " bytes, index.json says " +
                std::to_string(entry->bytes) + " (truncated or appended)");
      }
      if (sha != entry->sha256) {
        throw FileError(file,
                        "sha256 " + sha + " does not match index.json (" +
                            entry->sha256 + "): the file is corrupt");
      }
    }
    if (structure || entry == nullptr) {
      const auto reader = OpenShard(file);
      if (entry != nullptr && reader->size() != entry->nsamples) {
        throw FileError(file,
                        "holds " + std::to_string(reader->size()) +
                            " samples, index.json says " +
                            std::to_string(entry->nsamples));
      }
    }
    check.ok = true;
  } catch (const std::exception& e) {
    check.ok = false;
    check.reason = e.what();
  }
  return check;
}

// Every shard of one dataset folder; `only_url` (when set) picks one.
// Shards of the dataset folder that VerifyDataset checks (0 when its index
// is unusable), for the progress total.
uint64_t CountIndexedShards(const fs::path& folder) {
  try {
    return ReadShardIndex(folder).shards.size();
  } catch (const std::exception&) {
    return 0;
  }
}

VerifyReport VerifyDataset(const fs::path& folder,
                           bool structure,
                           ProgressCounter& counter,
                           const std::string* only_url = nullptr) {
  VerifyReport report;
  report.dir = folder;
  ShardIndex index;
  try {
    index = ReadShardIndex(folder);
  } catch (const std::exception& e) {
    report.index_error = e.what();
    return report;
  }
  for (const ShardIndexEntry& entry : index.shards) {
    if (only_url != nullptr && entry.url != *only_url) continue;
    if (counter.Stopped()) break;
    report.shards.push_back(
        CheckShard(index.dir / entry.url, &entry, structure));
    counter.Advance(1, report.shards.back().ok ? 0 : 1);
  }
  return report;
}

VerifyReport VerifyShardFile(const fs::path& file,
                             bool structure,
                             ProgressCounter& counter) {
  const fs::path folder = FolderOf(file);
  const std::string url = file.filename().string();
  std::error_code error;
  if (fs::exists(folder / "index.json", error)) {
    VerifyReport report = VerifyDataset(folder, structure, counter, &url);
    if (!report.index_error.empty() || !report.shards.empty()) return report;
  }
  VerifyReport report;  // not listed by an index: its structure alone
  report.dir = folder;
  report.shards.push_back(CheckShard(file, nullptr, structure));
  counter.Advance(1, report.shards.back().ok ? 0 : 1);
  return report;
}

VerifyReport VerifyTarget(const ShardTarget& target,
                          bool structure,
                          ProgressCounter& counter) {
  if (target.kind == ShardTargetKind::kShardFile) {
    return VerifyShardFile(target.path, structure, counter);
  }
  if (target.kind == ShardTargetKind::kDataset) {
    return VerifyDataset(target.path, structure, counter);
  }
  VerifyReport report;
  report.dir = target.path;
  for (const fs::path& folder : target.datasets) {
    const VerifyReport sub = VerifyDataset(folder, structure, counter);
    const std::string name =
        folder.lexically_relative(target.path).generic_string();
    if (!sub.index_error.empty()) {
      report.shards.push_back({name + "/index.json", false, sub.index_error});
      report.index_error += (report.index_error.empty() ? "" : "; ") + name +
                            "/index.json: " + sub.index_error;
    }
    for (ShardCheck check : sub.shards) {
      check.url = name + "/" + check.url;
      report.shards.push_back(check);
    }
  }
  return report;
}

}  // namespace

VerifyReport VerifyShards(const ShardTarget& target,
                          bool structure,
                          const ProgressCallback& progress) {
  uint64_t total = 1;  // a shard file
  if (target.kind == ShardTargetKind::kDataset) {
    total = CountIndexedShards(target.path);
  } else if (target.kind == ShardTargetKind::kCorpus) {
    total = 0;
    for (const fs::path& folder : target.datasets)
      total += CountIndexedShards(folder);
  }
  ProgressCounter counter(progress, total);
  VerifyReport report = VerifyTarget(target, structure, counter);
  counter.ThrowIfStopped();
  return report;
}

VerifyReport VerifyShards(const fs::path& path,
                          bool structure,
                          const ProgressCallback& progress) {
  ShardTarget target;
  try {
    target = ResolveShardTarget(path);
  } catch (const std::exception& e) {
    VerifyReport report;
    report.dir = path;
    report.index_error = e.what();
    return report;
  }
  return VerifyShards(target, structure, progress);
}

double InspectReport::valid_fraction() const {
  return total_pixels ? static_cast<double>(valid_pixels) /
                            static_cast<double>(total_pixels)
                      : 0.0;
}

nlohmann::json InspectReport::ToJson() const {
  nlohmann::json doc;
  doc["num_samples"] = num_samples;
  doc["num_shards"] = num_shards;
  doc["samples"] = samples;
  doc["image_sizes"] = image_sizes;
  doc["total_pixels"] = total_pixels;
  doc["valid_pixels"] = valid_pixels;
  doc["valid_fraction"] = valid_fraction();
  doc["flow_magnitude_percentiles"] = magnitude_percentiles;
  doc["flow_codecs"] = flow_codecs;
  return doc;
}

std::string InspectReport::Report() const {
  std::ostringstream out;
  out << CountOf(num_samples, "sample") << " in "
      << CountOf(num_shards, "shard") << "\n";
  for (const auto& [dataset, tasks] : samples) {
    out << "  " << dataset << ":";
    for (const auto& [task, n] : tasks) out << " " << task << "=" << n;
    out << "\n";
  }
  out << "image sizes:";
  for (const auto& [size, n] : image_sizes)
    out << " " << size << " (" << n << ")";
  out << "\nvalid fraction: " << std::fixed << std::setprecision(4)
      << valid_fraction() << "\n";
  out << "flow magnitude (px) percentiles:";
  // In increasing order ("99.9" sorts before "100" only as a number).
  for (const auto& [key, label] :
       {std::pair<const char*, const char*>{"50", "p50"},
        {"90", "p90"},
        {"99", "p99"},
        {"99.9", "p99.9"},
        {"100", "max"}}) {
    const auto it = magnitude_percentiles.find(key);
    if (it == magnitude_percentiles.end()) continue;
    out << " " << label << "=" << std::setprecision(3) << it->second;
  }
  out << "\n";
  return out.str();
}

InspectReport InspectShards(const fs::path& path,
                            uint64_t limit,
                            const ProgressCallback& progress) {
  return InspectShards(ResolveShardTarget(path), limit, progress);
}

InspectReport InspectShards(const ShardTarget& target,
                            uint64_t limit,
                            const ProgressCallback& progress) {
  InspectReport report;
  const size_t num_bins =
      static_cast<size_t>(kBinsPerPixel * kMaxHistogramPixels) + 1;
  std::vector<uint64_t> histogram(num_bins, 0);
  double max_magnitude = 0.0;
  const std::vector<std::unique_ptr<ShardReader>> shards = OpenShards(target);
  report.num_shards = shards.size();
  uint64_t total = 0;
  for (const auto& shard : shards) total += shard->size();
  ProgressCounter counter(progress, limit ? std::min(limit, total) : total);
  for (const auto& shard : shards) {
    for (const std::string& key : shard->keys()) {
      if (limit && report.num_samples >= limit) break;
      if (counter.Stopped()) break;
      const Sample sample = shard->GetSample(key);
      ++report.num_samples;
      counter.Advance();
      const std::string name =
          sample.meta.value("dataset", std::string("unknown"));
      const std::string task =
          sample.meta.value("task", std::string("unknown"));
      ++report.samples[name][task];
      ++report.image_sizes[std::to_string(sample.flow.width()) + "x" +
                           std::to_string(sample.flow.height())];
      const auto* tar = dynamic_cast<const TarShardReader*>(shard.get());
      std::string codec = tar ? "npy" : "hdf5_float32";
      if (tar) {
        for (const TarEntry& e : tar->Members(key)) {
          if (e.name.ends_with(".flow.png")) codec = "kitti16";
        }
      }
      ++report.flow_codecs[codec];
      report.total_pixels += static_cast<uint64_t>(sample.flow.flow.total());
      for (int y = 0; y < sample.flow.flow.rows; ++y) {
        const cv::Vec2f* uv = sample.flow.flow.ptr<cv::Vec2f>(y);
        const uint8_t* valid = sample.flow.valid.ptr<uint8_t>(y);
        for (int x = 0; x < sample.flow.flow.cols; ++x) {
          if (!valid[x]) continue;
          ++report.valid_pixels;
          const double m = std::hypot(static_cast<double>(uv[x][0]),
                                      static_cast<double>(uv[x][1]));
          max_magnitude = std::max(max_magnitude, m);
          const size_t bin = static_cast<size_t>(std::min(
              std::ceil(m * kBinsPerPixel), static_cast<double>(num_bins - 1)));
          ++histogram[bin];
        }
      }
    }
  }
  if (report.valid_pixels) {
    for (const double p : {50.0, 90.0, 99.0, 99.9}) {
      const double target =
          p / 100.0 * static_cast<double>(report.valid_pixels);
      uint64_t cumulative = 0;
      size_t bin = 0;
      for (; bin < num_bins; ++bin) {
        cumulative += histogram[bin];
        if (static_cast<double>(cumulative) >= target) break;
      }
      std::ostringstream label;
      label << p;
      report.magnitude_percentiles[label.str()] =
          std::min(static_cast<double>(bin) / kBinsPerPixel, max_magnitude);
    }
    report.magnitude_percentiles["100"] = max_magnitude;
  }
  counter.ThrowIfStopped();
  return report;
}

}  // namespace panconvert
