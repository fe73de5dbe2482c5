#include "readers/registry.h"

#include <gtest/gtest.h>

#include <set>
#include <string>

namespace panconvert {
namespace {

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
  for (const DatasetInfo& info : Datasets()) {
    (info.role == DatasetRole::kTraining ? seen_training : seen_evaluation)
        .insert(std::string(info.name));
  }
  EXPECT_EQ(seen_training, training);
  EXPECT_EQ(seen_evaluation, evaluation);
}

TEST(DatasetRegistry, EntriesAreComplete) {
  std::set<std::string_view> names;
  for (const DatasetInfo& info : Datasets()) {
    SCOPED_TRACE(std::string(info.name));
    EXPECT_TRUE(names.insert(info.name).second) << "duplicate name";
    EXPECT_FALSE(info.tasks.empty());
    EXPECT_FALSE(info.description.empty());
    EXPECT_FALSE(info.display_name.empty());
    // Names are valid sample-key prefixes: [a-z0-9_] only.
    for (char c : info.name) {
      EXPECT_TRUE((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_');
    }
    if (info.status == ReaderStatus::kPlanned) {
      EXPECT_FALSE(info.planned_in.empty());
    }
  }
}

TEST(DatasetRegistry, Lookup) {
  EXPECT_EQ(GetDataset("hypersim").display_name, "Hypersim");
  EXPECT_EQ(FindDataset("nope"), nullptr);
  try {
    GetDataset("nope");
    FAIL() << "expected a throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("megadepth"), std::string::npos);
  }
  EXPECT_EQ(TaskKindName(TaskKind::kPosed), "posed");
}

}  // namespace
}  // namespace panconvert
