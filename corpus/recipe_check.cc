#include "corpus/recipe_check.h"

#include "corpus/corpus_build.h"
#include "formats/file_error.h"
#include "formats/shard_sample.h"
#include "readers/registry.h"

#include <algorithm>
#include <fstream>
#include <sstream>

namespace panconvert {
namespace fs = std::filesystem;

namespace {

constexpr TaskKind kTaskColumns[] = {
    TaskKind::kFlow, TaskKind::kStereo, TaskKind::kPosed};

// Sets status / problem when the root itself is missing or empty.
bool CheckRoot(RecipeDatasetCheck& check) {
  std::error_code error;
  if (!fs::exists(check.root, error)) {
    check.status = "missing";
    check.problem = check.root.string() + ": no such folder";
  } else if (!fs::is_directory(check.root, error)) {
    check.status = "missing";
    check.problem = check.root.string() + ": not a folder";
  } else if (fs::is_empty(check.root, error)) {
    check.status = "empty";
    check.problem = check.root.string() + ": the folder is empty";
  } else if (error) {
    check.status = "unreadable";
    check.problem = check.root.string() + ": " + error.message();
  }
  return check.status.empty();
}

// Non-empty lines of `path`; 0 when it does not exist.
uint64_t CountLines(const fs::path& path) {
  std::ifstream in(path);
  uint64_t lines = 0;
  for (std::string line; std::getline(in, line);) {
    if (!line.empty()) ++lines;
  }
  return lines;
}

RecipeDatasetCheck CheckDataset(const Recipe& recipe,
                                const RecipeDataset& entry,
                                const fs::path& out_dir) {
  RecipeDatasetCheck check;
  check.name = entry.name;
  check.root = entry.root;
  for (const TaskKind task : kTaskColumns) {
    check.samples[std::string(TaskKindName(task))] = 0;
  }
  if (!out_dir.empty()) {
    check.rejects = CountLines(out_dir / entry.name / "rejects.jsonl");
  }
  if (!CheckRoot(check)) return check;
  try {
    const std::unique_ptr<SampleSource> source =
        OpenRecipeDataset(recipe, entry);
    check.total = source->NumSamples();
    for (size_t i = 0; i < source->NumSamples(); ++i) {
      ++check.samples[std::string(TaskKindName(source->Describe(i).task))];
    }
  } catch (const FileError& e) {
    check.status = "unreadable";
    check.problem = e.what();
    return check;
  } catch (const SampleError& e) {
    check.status = "unreadable";
    check.problem = e.what();
    return check;
  }
  if (check.total == 0) {
    check.status = "empty";
    check.problem =
        check.root.string() + ": no samples found with the recipe's options";
  }
  return check;
}

}  // namespace

bool RecipeCheck::ok() const {
  return complete &&
         std::all_of(
             datasets.begin(), datasets.end(), [](const RecipeDatasetCheck& d) {
               return d.status.empty();
             });
}

nlohmann::json RecipeCheck::ToJson() const {
  nlohmann::json rows = nlohmann::json::array();
  nlohmann::json missing = nlohmann::json::array();
  for (const RecipeDatasetCheck& d : datasets) {
    rows.push_back(
        {{"dataset", d.name},
         {"root", d.root.string()},
         {"samples", d.samples},
         {"total", d.total},
         {"rejects", d.rejects},
         {"status", d.status.empty() ? std::string("ok") : d.status},
         {"missing",
          d.status.empty() ? nlohmann::json() : nlohmann::json(d.problem)}});
    if (!d.status.empty()) {
      missing.push_back({{"dataset", d.name},
                         {"root", d.root.string()},
                         {"status", d.status},
                         {"reason", d.problem}});
    }
  }
  return {{"recipe", recipe},
          {"ok", ok()},
          {"complete", complete},
          {"datasets", rows},
          {"missing", missing}};
}

std::string RecipeCheck::Table() const {
  std::vector<std::vector<std::string>> cells = {
      {"dataset", "root", "flow", "stereo", "posed", "rejects", "missing"}};
  for (const RecipeDatasetCheck& d : datasets) {
    std::vector<std::string> row = {d.name, d.root.string()};
    for (const TaskKind task : kTaskColumns) {
      row.push_back(
          std::to_string(d.samples.at(std::string(TaskKindName(task)))));
    }
    row.push_back(std::to_string(d.rejects));
    row.push_back(d.status.empty() ? "-" : d.status);
    cells.push_back(row);
  }
  std::vector<size_t> width(cells[0].size(), 0);
  for (const auto& row : cells) {
    for (size_t c = 0; c < row.size(); ++c) {
      width[c] = std::max(width[c], row[c].size());
    }
  }
  std::ostringstream out;
  for (const auto& row : cells) {
    std::string line;
    for (size_t c = 0; c < row.size(); ++c) {
      // Names and roots left-aligned, counts right-aligned.
      const std::string pad(width[c] - row[c].size(), ' ');
      const bool left = c < 2 || c + 1 == row.size();
      line += (c ? "  " : "") + (left ? row[c] + pad : pad + row[c]);
    }
    out << line.substr(0, line.find_last_not_of(' ') + 1) << "\n";
  }
  uint64_t bad = 0;
  for (const RecipeDatasetCheck& d : datasets) bad += d.status.empty() ? 0 : 1;
  if (bad > 0) {
    out << bad << " of " << datasets.size()
        << " datasets cannot be built (missing or empty roots):\n";
    for (const RecipeDatasetCheck& d : datasets) {
      if (!d.status.empty()) out << "  " << d.name << ": " << d.problem << "\n";
    }
  }
  if (!complete) out << "stopped before every dataset was checked\n";
  return out.str();
}

RecipeCheck CheckRecipeOnDisk(const Recipe& recipe,
                              const fs::path& out_dir,
                              const std::function<bool()>& keep_going) {
  RecipeCheck check;
  check.recipe = recipe.name;
  for (const RecipeDataset& entry : recipe.datasets) {
    if (keep_going && !keep_going()) {
      check.complete = false;
      break;
    }
    check.datasets.push_back(CheckDataset(recipe, entry, out_dir));
  }
  return check;
}

}  // namespace panconvert
