#include "pipeline/folder_files.h"

#include "core/sha256.h"
#include "formats/tar.h"
#include "formats/test_util.h"
#include "pipeline/folder_test_util.h"

#include <gtest/gtest.h>

#include <filesystem>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

using testing::TestDir;
using testing::WriteText;

TEST(FolderFiles, FileSha256HashesEveryByteAndEmptyFiles) {
  const fs::path dir = TestDir();
  WriteText(dir / "empty", "");
  WriteText(dir / "text", "shard bytes");
  uint64_t size = 99;
  EXPECT_EQ(FileSha256(dir / "empty", &size), Sha256Hex(""));
  EXPECT_EQ(size, 0u);
  EXPECT_EQ(FileSha256(dir / "text", &size), Sha256Hex("shard bytes"));
  EXPECT_EQ(size, 11u);
  EXPECT_EQ(ReadTextIfPresent(dir / "text"), "shard bytes");
  EXPECT_EQ(ReadTextIfPresent(dir / "missing"), std::nullopt);
  EXPECT_EQ(ReadTextIfPresent(dir), std::nullopt);
  fs::remove_all(dir);
}

TEST(FolderFiles, ShardVerifiesOnlyAgainstAMatchingRecord) {
  const fs::path dir = TestDir();
  PlannedShard shard;
  shard.index = 3;
  shard.url = "shard-000003.tar";
  shard.first = 30;
  shard.count = 10;
  const std::string bytes = "the shard's bytes";
  WriteText(dir / shard.url, bytes);
  EXPECT_FALSE(ShardVerifies(dir, shard, "plan"));  // no record yet
  const nlohmann::json record = {{"record_version", kRecordVersion},
                                 {"plan_sha256", "plan"},
                                 {"shard", 3},
                                 {"url", shard.url},
                                 {"first", 30},
                                 {"count", 10},
                                 {"bytes", bytes.size()},
                                 {"sha256", Sha256Hex(bytes)}};
  WriteTextAtomically(RecordPath(dir, shard.url), record.dump());
  EXPECT_EQ(RecordPath(dir, shard.url), dir / "shard-000003.tar.record.json");
  EXPECT_TRUE(ShardVerifies(dir, shard, "plan"));
  EXPECT_FALSE(ShardVerifies(dir, shard, "another plan"));
  PlannedShard moved = shard;
  moved.first = 31;
  EXPECT_FALSE(ShardVerifies(dir, moved, "plan"));

  WriteText(dir / shard.url, "the shard's bytez");  // same size, altered
  EXPECT_FALSE(ShardVerifies(dir, shard, "plan"));
  WriteText(dir / shard.url, "the shard");  // truncated
  EXPECT_FALSE(ShardVerifies(dir, shard, "plan"));
  WriteText(RecordPath(dir, shard.url), "{not json");
  WriteText(dir / shard.url, bytes);
  EXPECT_FALSE(ShardVerifies(dir, shard, "plan"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace panconvert
