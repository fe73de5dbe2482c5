#include "readers/registry.h"

#include "formats/test_util.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

std::vector<std::string> RegistryNames() {
  std::vector<std::string> names;
  for (const Reader* reader : Readers()) {
    names.emplace_back(reader->name());
  }
  return names;
}

fs::path SourceDir() {
  const char* source = std::getenv("PANCONVERT_SOURCE_DIR");
  return source == nullptr ? fs::path() : fs::path(source);
}

TEST(DatasetRegistry, ListsTheDesignNames) {
  // DESIGN.md §5: 13 training datasets and 7 evaluation sets.
  const std::set<std::string> training = {"flyingchairs",
                                          "flyingthings3d",
                                          "monkaa",
                                          "autoflow",
                                          "dynamic_replica",
                                          "tartanair",
                                          "kubric",
                                          "cvo",
                                          "vkitti2",
                                          "hypersim",
                                          "megadepth",
                                          "crestereo",
                                          "fallingthings"};
  const std::set<std::string> evaluation = {"sintel",
                                            "kitti2012",
                                            "kitti2015",
                                            "middlebury2014",
                                            "eth3d",
                                            "spring",
                                            "booster"};
  std::set<std::string> seen_training, seen_evaluation;
  for (const Reader* reader : Readers()) {
    (reader->spec().role == DatasetRole::kTraining ? seen_training
                                                   : seen_evaluation)
        .insert(std::string(reader->name()));
  }
  EXPECT_EQ(seen_training, training);
  EXPECT_EQ(seen_evaluation, evaluation);
}

TEST(DatasetRegistry, SpecsAreComplete) {
  std::set<std::string_view> names;
  for (const Reader* reader : Readers()) {
    const ReaderSpec& spec = reader->spec();
    SCOPED_TRACE(std::string(spec.name));
    EXPECT_TRUE(names.insert(spec.name).second) << "duplicate name";
    EXPECT_FALSE(spec.tasks.empty());
    EXPECT_FALSE(spec.layout.empty());
    EXPECT_FALSE(spec.display_name.empty());
    EXPECT_NE(spec.synth, nullptr) << "every reader has its generator";
    // Names are valid sample-key prefixes: [a-z0-9_] only.
    for (char c : spec.name) {
      EXPECT_TRUE((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_');
    }
    std::set<std::string_view> options;
    for (const ReaderOptionSpec& option : spec.options) {
      EXPECT_TRUE(options.insert(option.name).second) << option.name;
      EXPECT_FALSE(option.help.empty()) << option.name;
      if (option.kind != ReaderOptionSpec::Kind::kPath) {
        EXPECT_GE(option.default_value, option.min) << option.name;
        EXPECT_LE(option.default_value, option.max) << option.name;
      }
    }
  }
}

// The recipe schema's dataset list is the registry's, in its order.
TEST(DatasetRegistry, RecipeSchemaListsTheRegistry) {
  if (SourceDir().empty()) GTEST_SKIP() << "PANCONVERT_SOURCE_DIR is not set";
  std::ifstream in(SourceDir() / "manifests" / "recipe.schema.json");
  ASSERT_TRUE(in) << "manifests/recipe.schema.json";
  const nlohmann::json schema = nlohmann::json::parse(in);
  const std::vector<std::string> listed =
      schema.at("$defs").at("dataset").at("properties").at("name").at("enum");
  EXPECT_EQ(listed, RegistryNames())
      << "manifests/recipe.schema.json's dataset names differ from the "
         "registry (readers/registry.cc)";
}

// Every spec's docs page exists and names its dataset's registry name.
TEST(DatasetRegistry, DocsPagesExist) {
  if (SourceDir().empty()) GTEST_SKIP() << "PANCONVERT_SOURCE_DIR is not set";
  for (const Reader* reader : Readers()) {
    const fs::path page = SourceDir() / reader->spec().docs;
    SCOPED_TRACE(page.string());
    ASSERT_FALSE(reader->spec().docs.empty());
    std::ifstream in(page);
    ASSERT_TRUE(in) << "missing docs page";
    const std::string text((std::istreambuf_iterator<char>(in)), {});
    EXPECT_NE(text.find(std::string(reader->name())), std::string::npos);
  }
}

TEST(DatasetRegistry, Lookup) {
  EXPECT_EQ(GetReader("hypersim").spec().display_name, "Hypersim");
  EXPECT_EQ(FindReader("nope"), nullptr);
  try {
    GetReader("nope");
    FAIL() << "expected a throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("megadepth"), std::string::npos);
  }
  EXPECT_EQ(TaskKindName(TaskKind::kPosed), "posed");
}

// Open checks the options against the spec before the reader plans.
TEST(DatasetRegistry, OpenChecksOptionsAgainstTheSpec) {
  const Reader& megadepth = GetReader("megadepth");
  ReaderOptions options;
  options.root = "/nonexistent";
  const auto message = [&](const ReaderOptions& o) {
    try {
      megadepth.Open(o);
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  ReaderOptions o = options;
  o.tasks = {TaskKind::kFlow};
  EXPECT_NE(message(o).find("does not emit flow"), std::string::npos);
  o = options;
  o.declared = {{"min_overlapp", 0.2}};
  EXPECT_NE(message(o).find("unknown option 'min_overlapp' for megadepth"),
            std::string::npos)
      << message(o);
  o.declared = {{"min_overlap", 1.5}};
  EXPECT_NE(message(o).find("must lie in [0.0, 1.0]"), std::string::npos)
      << message(o);
  o.declared = {{"pairs_per_image", 2.5}};
  EXPECT_NE(message(o).find("must be an integer"), std::string::npos);
  o.declared = {{"pairs_file", 3}};
  EXPECT_NE(message(o).find("must be a file path"), std::string::npos);
  o.declared = {{"min_overlap", 0.2}};
  EXPECT_NE(message(o).find("does not exist"), std::string::npos)
      << "valid options reach the root check: " << message(o);
  o = options;
  o.split_file = "/x.txt";
  EXPECT_NE(message(o).find("--split-file does not apply to megadepth"),
            std::string::npos);

  const ReaderOptions checked =
      CheckReaderOptions(megadepth.spec(), ReaderOptions());
  EXPECT_EQ(checked.declared.at("min_overlap").get<double>(), 0.1);
  EXPECT_EQ(checked.declared.at("pairs_per_image").get<int>(), 10);
  EXPECT_FALSE(checked.declared.contains("pairs_file"));
}

}  // namespace
}  // namespace panconvert
