#pragma once

// `panconvert build RECIPE --check` (docs/recipes.md): every dataset of a
// recipe opened with its reader exactly as the build would open it
// (OpenRecipeDataset: the recipe's options, pairs files, augmentation) and
// enumerated on disk, without converting anything, so that every missing or
// empty root is reported at once before hours are spent.

#include "corpus/recipe.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace panconvert {

struct RecipeDatasetCheck {
  std::string name;
  std::filesystem::path root;
  // Task name ("flow", "stereo", "posed") -> enumerated samples.
  std::map<std::string, uint64_t> samples;
  uint64_t total = 0;
  // Lines of OUT/<dataset>/rejects.jsonl from an earlier build; 0 without.
  uint64_t rejects = 0;
  // "" when the dataset enumerates samples, else "missing" (no root),
  // "empty" (an empty root, or nothing the reader recognises) or
  // "unreadable" (the reader's error), with the reason in `problem`.
  std::string status;
  std::string problem;
};

struct RecipeCheck {
  std::string recipe;
  std::vector<RecipeDatasetCheck> datasets;
  // False when a callback asked to stop before every dataset was checked.
  bool complete = true;

  // Every dataset checked and none has a problem.
  bool ok() const;
  // {"recipe", "ok", "datasets": [{"dataset", "root", "samples": {task: n},
  // "total", "rejects", "status", "missing": reason | null}], "missing":
  // [{"dataset", "root", "status", "reason"}]}.
  nlohmann::json ToJson() const;
  // One table (dataset, root, samples per task, rejects, missing), then
  // every problem on its own line.
  std::string Table() const;
};

// Opens and enumerates every dataset of `recipe`; rejects are read from
// `out_dir` when it holds an earlier build (empty path: none). A dataset
// whose root is missing, empty or unreadable is recorded, never thrown;
// IoError and std::invalid_argument (a bad recipe option) propagate.
// `keep_going` (may be empty) is asked before each dataset; false stops.
RecipeCheck CheckRecipeOnDisk(const Recipe& recipe,
                              const std::filesystem::path& out_dir,
                              const std::function<bool()>& keep_going = {});

}  // namespace panconvert
