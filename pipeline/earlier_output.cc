#include "pipeline/earlier_output.h"

#include "formats/atomic_file.h"
#include "formats/file_error.h"
#include "pipeline/folder_files.h"
#include "pipeline/output_folder.h"

#include <functional>
#include <stdexcept>
#include <string_view>
#include <system_error>
#include <vector>

namespace panconvert {
namespace fs = std::filesystem;

namespace {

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

}  // namespace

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

}  // namespace panconvert
