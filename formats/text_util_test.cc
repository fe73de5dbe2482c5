#include "formats/text_util.h"

#include <gtest/gtest.h>

namespace panconvert {
namespace {

TEST(EditDistance, CountsInsertionsDeletionsSubstitutions) {
  EXPECT_EQ(EditDistance("", ""), 0u);
  EXPECT_EQ(EditDistance("abc", ""), 3u);
  EXPECT_EQ(EditDistance("kitten", "sitting"), 3u);
  EXPECT_EQ(EditDistance("flyingchair", "flyingchairs"), 1u);
  // With a bound the result only has to exceed it.
  EXPECT_GT(EditDistance("aaaaaaaa", "bbbbbbbb", 2), 2u);
  EXPECT_EQ(EditDistance("kitten", "sitting", 3), 3u);
}

TEST(NearestStrings, FewestEditsThenLongestPrefix) {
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
