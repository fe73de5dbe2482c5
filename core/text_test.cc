#include "core/text.h"

#include <gtest/gtest.h>

namespace panconvert {
namespace {

TEST(Text, CountsTakeTheSingularForOne) {
  EXPECT_EQ(CountOf(1, "shard"), "1 shard");
  EXPECT_EQ(CountOf(0, "shard"), "0 shards");
  EXPECT_EQ(CountOf(141, "sample"), "141 samples");
  EXPECT_EQ(Plural("pass"), "pass");
}

TEST(Text, SecondsHaveTwoDecimals) {
  EXPECT_EQ(Seconds(0.269422), "0.27 s");
  EXPECT_EQ(Seconds(12.5), "12.50 s");
}

TEST(Text, EditDistanceCountsInsertionsDeletionsSubstitutions) {
  EXPECT_EQ(EditDistance("", ""), 0u);
  EXPECT_EQ(EditDistance("flyingchair", "flyingchairs"), 1u);
  EXPECT_EQ(EditDistance("--outt", "--out"), 1u);
  EXPECT_EQ(EditDistance("kitten", "sitting"), 3u);
  EXPECT_EQ(EditDistance("abc", ""), 3u);
  EXPECT_EQ(EditDistance("", "abc"), 3u);
}

TEST(Text, NearestWordSuggestsPlausibleTyposOnly) {
  const std::vector<std::string> commands = {
      "flyingchairs", "flyingthings3d", "kitti2015", "kitti2012", "verify"};
  EXPECT_EQ(NearestWord("flyingchair", commands), "flyingchairs");
  EXPECT_EQ(NearestWord("kitti2016", commands), "kitti2015");
  EXPECT_EQ(NearestWord("verfy", commands), "verify");
  EXPECT_EQ(NearestWord("flyingth", commands), "flyingthings3d");
  EXPECT_EQ(NearestWord("zzzzzz", commands), "");
  EXPECT_EQ(NearestWord("--outt", {"--out", "--root", "--tasks"}), "--out");
}

}  // namespace
}  // namespace panconvert
