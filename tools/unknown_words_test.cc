#include "tools/unknown_words.h"

#include <gtest/gtest.h>

namespace panconvert::tools {
namespace {

class UnknownWords : public ::testing::Test {
 protected:
  UnknownWords() {
    app_.set_version_flag("--version", "1");
    CLI::App* chairs = app_.add_subcommand("flyingchairs", "");
    chairs->add_option("--root", text_)->required();
    chairs->add_option("--out", text_)->required();
    chairs->add_option("--limit", number_);
    chairs->add_flag("--json", flag_);
    CLI::App* verify = app_.add_subcommand("verify", "");
    verify->add_option("SHARDS", text_);
    app_.add_subcommand("bench", "")->prefix_command();
  }
  std::string Find(std::vector<std::string> args) {
    return FindUnknownWord(app_, args);
  }
  CLI::App app_;
  std::string text_;
  int number_ = 0;
  bool flag_ = false;
};

TEST_F(UnknownWords, NamesAnUnknownCommandWithTheNearestOne) {
  EXPECT_EQ(Find({"flyingchair", "--root", "x"}),
            "unknown command 'flyingchair'; did you mean 'flyingchairs'? "
            "(panconvert --help lists the commands)");
  EXPECT_EQ(Find({"zzz"}),
            "unknown command 'zzz' (panconvert --help lists the commands)");
}

TEST_F(UnknownWords, NamesAnUnknownOptionOfTheCommandWithTheNearestOne) {
  EXPECT_EQ(Find({"flyingchairs", "--root", "r", "--outt", "y"}),
            "unknown option '--outt' for 'flyingchairs'; did you mean "
            "'--out'? (panconvert flyingchairs --help lists its options)");
  EXPECT_EQ(Find({"flyingchairs", "--outt=y"}).substr(0, 24),
            "unknown option '--outt' ");
  EXPECT_EQ(Find({"--verison"}),
            "unknown option '--verison'; did you mean '--version'?");
}

TEST_F(UnknownWords, AcceptsKnownWordsValuesNegativeNumbersAndHelp) {
  EXPECT_EQ(Find({"flyingchairs", "--root", "r", "--out=o", "--json"}), "");
  EXPECT_EQ(Find({"flyingchairs", "--limit", "-1"}), "");
  EXPECT_EQ(Find({"flyingchairs", "--help"}), "");
  EXPECT_EQ(Find({"verify", "dir", "-h"}), "");
  EXPECT_EQ(Find({"--version"}), "");
  EXPECT_EQ(Find({}), "");
  EXPECT_EQ(Find({"flyingchairs", "--", "--anything"}), "");
}

TEST(UnknownWordsOfAProgram, JudgesTheOptionsOfAnAppWithoutSubcommands) {
  CLI::App app{"", "panconvert bench"};
  bool flag = false;
  std::string text;
  app.add_flag("--json", flag);
  app.add_option("--panconvert", text);
  EXPECT_EQ(FindUnknownWord(app, {"--panconvert", "/bin/x", "--json"}), "");
  EXPECT_EQ(FindUnknownWord(app, {"--jsn"}),
            "unknown option '--jsn' for 'panconvert bench'; did you mean "
            "'--json'? (panconvert bench --help lists its options)");
}

TEST_F(UnknownWords, LeavesTheArgumentsOfAPrefixCommandToItsProgram) {
  EXPECT_EQ(Find({"bench", "--json", "--quick", "extra"}), "");
  EXPECT_EQ(Find({"flyingchairs", "--quick"}).substr(0, 25),
            "unknown option '--quick' ");
}

}  // namespace
}  // namespace panconvert::tools
