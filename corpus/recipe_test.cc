#include "corpus/recipe.h"

#include "formats/file_error.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <set>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

fs::path SourceDir() {
  // Set by ctest (cmake/PanconvertHelpers.cmake); else run from the source.
  const char* source = std::getenv("PANCONVERT_SOURCE_DIR");
  return source ? fs::path(source) : fs::current_path();
}

json ReadJson(const fs::path& path) {
  std::ifstream in(path);
  return json::parse(in);
}

RecipeEnvironment Env() {
  return [](const std::string& name) -> std::optional<std::string> {
    if (name == "PANCONVERT_DATA") return std::string("/data");
    return std::nullopt;
  };
}

json Minimal() {
  return json::parse(R"({
    "recipe_version": 1, "name": "t", "stages": ["stage2"],
    "augmentation": {"stereo": {"crop": [64, 96], "dy_min": -4, "dy_max": 4}},
    "datasets": [
      {"name": "tartanair", "root": "${PANCONVERT_DATA}/tartanair",
       "tasks": ["flow", "stereo"], "split": "Easy", "stages": ["stage2"],
       "augmentation": "stereo", "target_samples": 10, "weight": 2.5},
      {"name": "flyingchairs", "root": "/x$$y"}
    ]})");
}

// The error message of ParseRecipe on `doc`, or "" when it parses.
std::string ErrorOf(const json& doc) {
  try {
    ParseRecipe(doc, "r.json", Env());
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

// The recipe is refused with an error naming `field` and saying `reason`.
void ExpectFieldError(const json& doc,
                      const std::string& field,
                      const std::string& reason) {
  const std::string what = ErrorOf(doc);
  EXPECT_NE(what.find("r.json: " + field + ": "), std::string::npos) << what;
  EXPECT_NE(what.find(reason), std::string::npos) << what;
}

TEST(Recipe, ParsesFieldsVariablesAndNamedAugmentation) {
  const Recipe r = ParseRecipe(Minimal(), "r.json", Env());
  ASSERT_EQ(r.datasets.size(), 2u);
  const RecipeDataset& t = r.datasets[0];
  EXPECT_EQ(t.root, "/data/tartanair");
  EXPECT_EQ(t.tasks, (std::set<TaskKind>{TaskKind::kFlow, TaskKind::kStereo}));
  EXPECT_EQ(t.split, "Easy");
  EXPECT_EQ(t.target_samples, 10u);
  EXPECT_DOUBLE_EQ(t.weight, 2.5);
  ASSERT_TRUE(t.stereo_augmentation.has_value());
  EXPECT_EQ(t.stereo_augmentation->crop_height, 64);
  EXPECT_EQ(t.stereo_augmentation->crop_width, 96);
  EXPECT_EQ(t.stereo_augmentation->dy_min, -4);
  EXPECT_EQ(t.stereo_augmentation->rotation_k, (std::vector<int>{1, 3}));
  EXPECT_EQ(r.datasets[1].root, "/x$y");
  EXPECT_FALSE(r.datasets[1].stereo_augmentation.has_value());
  EXPECT_EQ(r.shard_samples, 1000u);
}

TEST(Recipe, ErrorsNameTheField) {
  json doc = Minimal();
  doc["datasets"][0]["tasks"][1] = "pose";
  ExpectFieldError(doc, "datasets[0].tasks[1]", "unknown task 'pose'");
  doc = Minimal();
  doc["datasets"][1]["tasks"] = {"stereo"};
  ExpectFieldError(
      doc, "datasets[1].tasks[0]", "flyingchairs does not emit 'stereo'");
  doc = Minimal();
  doc["datasets"][0]["colour"] = 1;
  ExpectFieldError(doc, "datasets[0].colour", "unknown field");
  doc = Minimal();
  doc["datasets"][0]["root"] = "${NOT_SET_ANYWHERE}/x";
  ExpectFieldError(
      doc, "datasets[0].root", "variable NOT_SET_ANYWHERE is not set");
  doc = Minimal();
  doc["datasets"][1]["name"] = "imagenet";
  ExpectFieldError(doc, "datasets[1].name", "unknown dataset 'imagenet'");
  doc = Minimal();
  doc["datasets"][1]["name"] = "tartanair";
  ExpectFieldError(doc, "datasets[1].name", "listed twice");
  doc = Minimal();
  doc["datasets"][0]["stages"] = {"stage9"};
  ExpectFieldError(doc, "datasets[0].stages[0]", "not declared");
  doc = Minimal();
  doc["datasets"][0]["split"] = "Medium";
  ExpectFieldError(doc, "datasets[0].split", "unknown --split 'Medium'");
  doc = Minimal();
  doc["augmentation"]["stereo"]["rotation_k"] = {1, 4};
  ExpectFieldError(doc, "augmentation.stereo.rotation_k[1]", "1, 2 or 3");
  doc = Minimal();
  doc["augmentation"]["stereo"]["dy_min"] = 9;
  ExpectFieldError(doc, "augmentation.stereo.dy_min", "<= dy_max");
  doc = Minimal();
  doc["datasets"][0]["augmentation"] = "strong";
  ExpectFieldError(
      doc, "datasets[0].augmentation", "no augmentation block named");
  doc = Minimal();
  doc["datasets"][0]["weight"] = -1;
  ExpectFieldError(doc, "datasets[0].weight", "must be in");
  doc = Minimal();
  doc["datasets"][0]["limit"] = "all";
  ExpectFieldError(doc, "datasets[0].limit", "non-negative integer");
  doc = Minimal();
  doc.erase("name");
  ExpectFieldError(doc, "name", "missing");
  doc = Minimal();
  doc["recipe_version"] = 2;
  ExpectFieldError(doc, "recipe_version", "must be 1");
  doc = Minimal();
  doc["datasets"][1]["pairs_file"] = "p.jsonl";
  ExpectFieldError(
      doc, "datasets[1].pairs_file", "flyingchairs takes no pairs file");
  doc = Minimal();
  doc["datasets"][1]["options"] = {{"window", 3}};
  ExpectFieldError(
      doc, "datasets[1].options", "unknown option 'window' for flyingchairs");
  doc = Minimal();
  doc["datasets"][1]["follow_symlinks"] = "yes";
  ExpectFieldError(doc, "datasets[1].follow_symlinks", "must be true or false");
}

TEST(Recipe, HostileValuesAreRefusedNotWrapped) {
  // Integers that a plain get<int>() would wrap into accepted values:
  // 2^32 + 8 -> 8 (a valid crop), 2^64 - 1 -> -1 (a valid dy), 2^32 + 1 -> 1.
  const json wraps_to_8 = json::parse("4294967304");
  const json wraps_to_minus_1 = json::parse("18446744073709551615");
  json doc = Minimal();
  doc["augmentation"]["stereo"]["crop"] = {wraps_to_8, 64};
  ExpectFieldError(doc, "augmentation.stereo.crop", "[8, 16384]");
  doc = Minimal();
  doc["augmentation"]["stereo"]["dy_min"] = wraps_to_minus_1;
  ExpectFieldError(doc, "augmentation.stereo.dy_min", "out of range");
  doc = Minimal();
  // json::array: a braced list of one json is a copy under Clang, an array
  // under GCC.
  doc["augmentation"]["stereo"]["rotation_k"] =
      json::array({json::parse("4294967297")});
  ExpectFieldError(doc, "augmentation.stereo.rotation_k[0]", "1, 2 or 3");
  // Negative counts, and a number beyond uint64 (parsed as floating point).
  doc = Minimal();
  doc["shard_samples"] = -5;
  ExpectFieldError(doc, "shard_samples", "non-negative integer");
  doc = Minimal();
  doc["shard_samples"] = 0;
  ExpectFieldError(doc, "shard_samples", ">= 1");
  doc = Minimal();
  doc["seed"] = json::parse("184467440737095516160");
  ExpectFieldError(doc, "seed", "non-negative integer");
  doc = Minimal();
  doc["datasets"][0]["limit"] = -1;
  ExpectFieldError(doc, "datasets[0].limit", "non-negative integer");
  doc = Minimal();
  doc["datasets"][0]["weight"] = 1e308;
  ExpectFieldError(doc, "datasets[0].weight", "must be in");
  // Dataset names become output folders (OUT/<name>): only registry names.
  for (const std::string name :
       {"../tartanair", "/tmp/x", "tartanair/../../x", "tartanair/", "."}) {
    doc = Minimal();
    doc["datasets"][1]["name"] = name;
    ExpectFieldError(doc, "datasets[1].name", "unknown dataset '" + name + "'");
  }
}

TEST(Recipe, LoadNamesTheFile) {
  const fs::path path =
      fs::temp_directory_path() / "panconvert_bad_recipe.json";
  std::ofstream(path) << "{ not json";
  try {
    LoadRecipe(path, Env());
    ADD_FAILURE() << "no error";
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find("panconvert_bad_recipe.json"),
              std::string::npos);
  }
  fs::remove(path);
  EXPECT_THROW(LoadRecipe(path, Env()), FileError);
}

// The schema in manifests/ and the loader accept the same fields.
TEST(Recipe, SchemaListsTheLoadersFields) {
  const json schema =
      ReadJson(SourceDir() / "manifests" / "recipe.schema.json");
  const auto keys = [](const json& properties) {
    std::set<std::string> out;
    for (const auto& [name, value] : properties.items()) out.insert(name);
    return out;
  };
  const auto as_set = [](const std::vector<std::string>& v) {
    return std::set<std::string>(v.begin(), v.end());
  };
  EXPECT_EQ(keys(schema["properties"]), as_set(RecipeTopLevelFields()));
  EXPECT_EQ(keys(schema["$defs"]["dataset"]["properties"]),
            as_set(RecipeDatasetFields()));
  EXPECT_EQ(keys(schema["$defs"]["augmentation"]["properties"]),
            as_set(RecipeAugmentationFields()));
  std::set<std::string> names;
  for (const json& n :
       schema["$defs"]["dataset"]["properties"]["name"]["enum"]) {
    names.insert(n.get<std::string>());
  }
  for (const Reader* reader : Readers()) {
    EXPECT_TRUE(names.count(std::string(reader->name()))) << reader->name();
  }
}

// The shipped recipes: panmatch.json lists the 13 training datasets with the
// paper's stage-3 subset; both parse wherever the readers exist.
TEST(Recipe, ShippedRecipes) {
  const json panmatch = ReadJson(SourceDir() / "manifests" / "panmatch.json");
  std::set<std::string> names, stage3;
  uint64_t target = 0;
  for (const json& d : panmatch["datasets"]) {
    names.insert(d["name"].get<std::string>());
    target += d["target_samples"].get<uint64_t>();
    for (const json& s : d["stages"]) {
      if (s == "stage3") stage3.insert(d["name"].get<std::string>());
    }
  }
  EXPECT_EQ(names.size(), 13u);
  for (const Reader* reader : Readers()) {
    if (reader->spec().role == DatasetRole::kTraining) {
      EXPECT_TRUE(names.count(std::string(reader->name()))) << reader->name();
    }
  }
  EXPECT_EQ(
      stage3,
      (std::set<std::string>{
          "flyingthings3d", "monkaa", "vkitti2", "hypersim", "crestereo"}));
  EXPECT_GT(target, 1'700'000u);
  EXPECT_LT(target, 1'900'000u);
  for (const char* name : {"panmatch.json", "synthetic-mini.json"}) {
    const Recipe r = LoadRecipe(SourceDir() / "manifests" / name, Env());
    EXPECT_EQ(r.datasets.size(), 13u) << name;
    EXPECT_EQ(r.datasets[0].root.parent_path(), "/data") << name;
  }
}

}  // namespace
}  // namespace panconvert
