#include "pipeline/earlier_output.h"

#include "formats/test_util.h"
#include "pipeline/folder_test_util.h"
#include "pipeline/output_folder.h"

#include <gtest/gtest.h>

#include <filesystem>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

using testing::MessageOf;
using testing::TestDir;
using testing::WriteText;

// A plan.json as the pipeline writes it, listing `urls`.
std::string PlanText(const std::vector<std::string>& urls,
                     const std::string& prefix = "shard") {
  nlohmann::json shards = nlohmann::json::array();
  for (const std::string& url : urls) shards.push_back({{"url", url}});
  return nlohmann::json{{"plan_version", 1},
                        {"options", {{"prefix", prefix}, {"format", "tar"}}},
                        {"datasets", {"tiny"}},
                        {"shards", shards}}
      .dump();
}

TEST(ReadEarlierOutput, ListsOnlyPlainNamesOfItsOwnDocuments) {
  const fs::path dir = TestDir();
  EXPECT_FALSE(ReadEarlierOutput(dir).ours());

  WriteText(dir / "plan.json",
            PlanText({"shard-000000.tar", "../outside.tar", "a/b.tar", ".."}));
  WriteText(dir / "index.json",
            nlohmann::json{{"__kind__", "wids-shard-index-v1"},
                           {"index_version", 1},
                           {"options", nlohmann::json::object()},
                           {"shardlist", {{{"url", "old-000000.tar"}}}}}
                .dump());
  const EarlierOutput earlier = ReadEarlierOutput(dir);
  EXPECT_TRUE(earlier.ours());
  ASSERT_TRUE(earlier.plan.has_value());
  ASSERT_TRUE(earlier.index.has_value());
  EXPECT_EQ(earlier.listed,
            (std::set<std::string>{"old-000000.tar",
                                   "old-000000.tar.record.json",
                                   "shard-000000.tar",
                                   "shard-000000.tar.record.json"}));
  fs::remove_all(dir);
}

TEST(ReadEarlierOutput, ADocumentPanconvertDidNotWriteIsInTheWay) {
  const fs::path dir = TestDir();
  WriteText(dir / "plan.json", "my own notes");
  const std::string plan_message = MessageOf([&] { ReadEarlierOutput(dir); });
  EXPECT_NE(plan_message.find("plan.json"), std::string::npos) << plan_message;
  EXPECT_NE(plan_message.find("not a panconvert record"), std::string::npos)
      << plan_message;
  EXPECT_THROW(ReadEarlierOutput(dir), FolderConflict);

  fs::remove(dir / "plan.json");
  WriteText(dir / "index.json",
            nlohmann::json{{"__kind__", "something-else"},
                           {"options", nlohmann::json::object()}}
                .dump());
  const std::string index_message = MessageOf([&] { ReadEarlierOutput(dir); });
  EXPECT_NE(index_message.find("wids-shard-index-v1"), std::string::npos)
      << index_message;
  fs::remove_all(dir);
}

TEST(CheckSameConversion, AnotherPrefixIsRefusedUnlessTakenOver) {
  const fs::path dir = TestDir();
  WriteText(dir / "plan.json", PlanText({}, "chairs"));
  const EarlierOutput earlier = ReadEarlierOutput(dir);
  ShardPlan plan;
  plan.json = nlohmann::json::parse(PlanText({}, "chairs"));
  PipelineOptions options;
  EXPECT_NO_THROW(CheckSameConversion(dir, earlier, plan, options));

  plan.json = nlohmann::json::parse(PlanText({}, "things"));
  const std::string message =
      MessageOf([&] { CheckSameConversion(dir, earlier, plan, options); });
  EXPECT_NE(message.find("prefix chairs (asked: things)"), std::string::npos)
      << message;
  EXPECT_THROW(CheckSameConversion(dir, earlier, plan, options),
               FolderConflict);
  options.take_over = true;
  EXPECT_NO_THROW(CheckSameConversion(dir, earlier, plan, options));
  fs::remove_all(dir);
}

TEST(CheckNothingForeignInTheWay, OnlyAnUnlistedExistingFileIsInTheWay) {
  const fs::path dir = TestDir();
  WriteText(dir / "plan.json", PlanText({"shard-000000.tar"}));
  WriteText(dir / "shard-000000.tar", "listed");
  WriteText(dir / "shard-000001.tar", "not listed");
  const EarlierOutput earlier = ReadEarlierOutput(dir);
  EXPECT_NO_THROW(CheckNothingForeignInTheWay(
      dir, earlier, {"shard-000000.tar", "shard-000002.tar"}));
  const std::string message = MessageOf(
      [&] { CheckNothingForeignInTheWay(dir, earlier, {"shard-000001.tar"}); });
  EXPECT_NE(message.find("shard-000001.tar is in the way"), std::string::npos)
      << message;
  fs::remove_all(dir);
}

TEST(RemoveStaleFiles, RemovesOnlyWhatTheRecordsListAndOwnTemporaryFiles) {
  const fs::path dir = TestDir();
  WriteText(dir / "plan.json",
            PlanText({"shard-000000.tar", "old-000000.tar"}));
  for (const char* name : {"shard-000000.tar",
                           "old-000000.tar",
                           "old-000000.tar.record.json",
                           "notes.txt",
                           ".notes.txt.tmp-12",
                           ".shard-000007.h5.tmp-12",
                           ".shard-000000.tar.tmp-12",
                           ".plan.json.tmp-3"}) {
    WriteText(dir / name, "x");
  }
  const EarlierOutput earlier = ReadEarlierOutput(dir);
  const std::set<std::string> planned = {"shard-000000.tar",
                                         "shard-000000.tar.record.json"};

  // A split worker removes only the temporary files of its own shards.
  const std::set<std::string> owned = {"shard-000000.tar"};
  RemoveStaleFiles(dir, earlier, planned, &owned, "shard");
  EXPECT_FALSE(fs::exists(dir / "old-000000.tar"));
  EXPECT_FALSE(fs::exists(dir / "old-000000.tar.record.json"));
  EXPECT_FALSE(fs::exists(dir / ".shard-000000.tar.tmp-12"));
  EXPECT_TRUE(fs::exists(dir / ".shard-000007.h5.tmp-12"));
  EXPECT_TRUE(fs::exists(dir / ".plan.json.tmp-3"));

  // Everyone else removes every temporary file of a name it writes.
  RemoveStaleFiles(dir, earlier, planned, nullptr, "shard");
  EXPECT_FALSE(fs::exists(dir / ".shard-000007.h5.tmp-12"));
  EXPECT_FALSE(fs::exists(dir / ".plan.json.tmp-3"));
  EXPECT_TRUE(fs::exists(dir / "shard-000000.tar"));
  EXPECT_TRUE(fs::exists(dir / "notes.txt"));
  EXPECT_TRUE(fs::exists(dir / ".notes.txt.tmp-12"));
  EXPECT_TRUE(fs::exists(dir / "plan.json"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace panconvert
