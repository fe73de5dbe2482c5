#pragma once

// Corpus recipes (docs/recipes.md): which datasets go into a
// training corpus, with which options, targets, stages and weights, and the
// stereo augmentation materialised at build time. The schema is
// manifests/recipe.schema.json; LoadRecipe checks the same rules and names
// the offending field ("datasets[3].tasks[1]: unknown task 'pose'").
//
// Dataset roots and file options may use ${VAR} (environment variables,
// e.g. ${PANCONVERT_DATA}/hypersim), expanded on load; an unset variable is
// an error naming the field and the variable.

#include "readers/registry.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace panconvert {

// Stereo augmentation (DESIGN.md §2, §5): a crop of img0, img1's window
// shifted down by dy rows, then k counter-clockwise quarter turns.
struct StereoAugmentation {
  int crop_width = 448;  // crops larger than the image are an error
  int crop_height = 448;
  // Probability that a sample gets a vertical shift; dy uniform over the
  // integers in [dy_min, dy_max] (DESIGN.md §5: [-32, 32]); dy = 0 allowed.
  double shift_probability = 1.0;
  int dy_min = -32;
  int dy_max = 32;
  // Probability of a rotation; k drawn with equal odds from rotation_k.
  double rotation_probability = 0.5;
  std::vector<int> rotation_k = {1, 3};

  nlohmann::json ToJson() const;
};

struct RecipeDataset {
  std::string name;  // registry name
  std::filesystem::path root;
  std::set<TaskKind> tasks;  // empty = all the reader emits
  std::string split;
  std::string pass;
  std::string camera;
  uint64_t limit = 0;  // 0 = all enumerated samples
  std::filesystem::path exclusion_file;
  std::filesystem::path split_file;
  bool follow_symlinks = false;  // --follow-symlinks
  // The reader's declared options (ReaderSpec::options), checked against
  // its spec; the recipe's "pairs_file" is options["pairs_file"].
  nlohmann::json options = nlohmann::json::object();
  uint64_t target_samples = 0;      // the paper's count (reported, not forced)
  double weight = 1.0;              // sampling weight in the mixture
  std::vector<std::string> stages;  // e.g. {"stage2", "stage3"}
  // Applied to the stereo samples of this dataset when set.
  std::optional<StereoAugmentation> stereo_augmentation;
};

struct Recipe {
  std::string name;
  std::string description;
  uint64_t seed = 0;
  uint64_t shard_samples = 1000;
  std::string flow_codec = "npy";
  std::vector<std::string> stages;  // declared stage names
  std::vector<RecipeDataset> datasets;
  std::filesystem::path path;  // where it was loaded from
};

// Environment lookup used for ${VAR}; the default reads getenv.
using RecipeEnvironment =
    std::function<std::optional<std::string>(const std::string& name)>;

// Parses and checks a recipe document. Throws std::invalid_argument naming
// the field (and `origin`, e.g. the file name) for unknown or missing fields,
// wrong types, unknown datasets/tasks/stages, duplicate datasets, unset
// variables, and choices the dataset's reader does not accept.
Recipe ParseRecipe(const nlohmann::json& document,
                   const std::string& origin,
                   const RecipeEnvironment& environment = {});

// Reads and parses a recipe file; FileError when it cannot be read or is not
// JSON, std::invalid_argument (naming the file and field) when it is invalid.
Recipe LoadRecipe(const std::filesystem::path& path,
                  const RecipeEnvironment& environment = {});

// The fields the loader accepts at the top level, per dataset and per
// augmentation block (compared with manifests/recipe.schema.json by a test).
const std::vector<std::string>& RecipeTopLevelFields();
const std::vector<std::string>& RecipeDatasetFields();
const std::vector<std::string>& RecipeAugmentationFields();

}  // namespace panconvert
