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

TEST(Text, BoundedEditDistanceStopsEarly) {
  EXPECT_EQ(EditDistance("", ""), 0u);
  EXPECT_EQ(EditDistance("abc", ""), 3u);
  EXPECT_EQ(EditDistance("kitten", "sitting"), 3u);
  EXPECT_EQ(EditDistance("flyingchair", "flyingchairs"), 1u);
  // With a bound the result only has to exceed it.
  EXPECT_GT(EditDistance("aaaaaaaa", "bbbbbbbb", 2), 2u);
  EXPECT_EQ(EditDistance("kitten", "sitting", 3), 3u);
}

TEST(Text, NearestStringsFewestEditsThenLongestPrefix) {
  const std::vector<std::string> keys = {"chairs_00010_00011",
                                         "chairs_00001_00002",
                                         "chairs_00002_00003",
                                         "things_00001_00002",
                                         "zzz"};
  const std::vector<std::string> near =
      NearestStrings(keys, "chairs_00001_00003", 3);
  ASSERT_EQ(near.size(), 3u);
  // One edit each: the longer common prefix first.
  EXPECT_EQ(near[0], "chairs_00001_00002");
  EXPECT_EQ(near[1], "chairs_00002_00003");
  EXPECT_EQ(NearestStrings(keys, "chairs_00001_00002", 1),
            std::vector<std::string>{"chairs_00001_00002"});
  // Nothing near and no shared prefix: no suggestion.
  EXPECT_TRUE(NearestStrings(keys, "q", 5).empty());
  EXPECT_TRUE(NearestStrings(keys, "chairs", 0).empty());
  // A prefix of a key suggests it although many edits away.
  EXPECT_EQ(NearestStrings(keys, "th", 1),
            std::vector<std::string>{"things_00001_00002"});
}

}  // namespace
}  // namespace panconvert
