#include "corpus/recipe_check.h"

#include "readers/flyingchairs.h"

#include <gtest/gtest.h>

#include <fstream>
#include <unistd.h>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

// FlyingChairs on disk, CREStereo's root missing, FallingThings' empty.
TEST(RecipeCheck, ListsEveryMissingOrEmptyRootAtOnce) {
  const fs::path data =
      fs::temp_directory_path() /
      ("panconvert_recipe_check_" + std::to_string(::getpid()));
  fs::remove_all(data);
  SynthOptions synth;
  synth.seed = 2;
  synth.out = data / "flyingchairs";
  synth.sequences = 3;
  FlyingChairsReader().Synth(synth);
  fs::create_directories(data / "fallingthings");
  const fs::path out = data / "corpus";
  fs::create_directories(out / "flyingchairs");
  std::ofstream(out / "flyingchairs" / "rejects.jsonl") << "{}\n{}\n";

  const json doc = {{"recipe_version", 1},
                    {"name", "check"},
                    {"stages", {"stage2"}},
                    {"datasets",
                     {{{"name", "flyingchairs"},
                       {"root", (data / "flyingchairs").string()},
                       {"stages", {"stage2"}}},
                      {{"name", "crestereo"},
                       {"root", (data / "crestereo").string()},
                       {"stages", {"stage2"}}},
                      {{"name", "fallingthings"},
                       {"root", (data / "fallingthings").string()},
                       {"stages", {"stage2"}}}}}};
  const Recipe recipe = ParseRecipe(doc, "check", [](const std::string&) {
    return std::optional<std::string>();
  });
  const RecipeCheck check = CheckRecipeOnDisk(recipe, out);
  ASSERT_EQ(check.datasets.size(), 3u);
  EXPECT_FALSE(check.ok());
  const RecipeDatasetCheck& chairs = check.datasets[0];
  EXPECT_EQ(chairs.status, "");
  EXPECT_EQ(chairs.samples.at("flow"), chairs.total);
  EXPECT_GT(chairs.total, 0u);
  EXPECT_EQ(chairs.rejects, 2u);
  EXPECT_EQ(check.datasets[1].status, "missing");
  EXPECT_NE(check.datasets[1].problem.find("crestereo"), std::string::npos);
  EXPECT_EQ(check.datasets[2].status, "empty");
  const json j = check.ToJson();
  EXPECT_EQ(j["missing"].size(), 2u);
  EXPECT_EQ(j["datasets"][0]["missing"], nullptr);
  const std::string table = check.Table();
  EXPECT_NE(table.find("2 of 3 datasets cannot be built"), std::string::npos)
      << table;
  EXPECT_NE(table.find((data / "fallingthings").string()), std::string::npos);

  // A stop request before the first dataset checks nothing.
  const RecipeCheck stopped =
      CheckRecipeOnDisk(recipe, out, [] { return false; });
  EXPECT_FALSE(stopped.complete);
  EXPECT_TRUE(stopped.datasets.empty());
  EXPECT_FALSE(stopped.ok());
  fs::remove_all(data);
}

}  // namespace
}  // namespace panconvert
