#include "tools/progress.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <iostream>
#include <sstream>
#include <vector>

namespace panconvert::tools {
namespace {

// std::cerr into a string for the lifetime of the object.
class CapturedStderr {
 public:
  CapturedStderr() : old_(std::cerr.rdbuf(text_.rdbuf())) {}
  ~CapturedStderr() { std::cerr.rdbuf(old_); }
  std::vector<nlohmann::json> JsonLines() const {
    std::vector<nlohmann::json> lines;
    std::istringstream in(text_.str());
    for (std::string line; std::getline(in, line);)
      lines.push_back(nlohmann::json::parse(line));
    return lines;
  }
  std::string Text() const { return text_.str(); }

 private:
  std::ostringstream text_;
  std::streambuf* old_;
};

TEST(ProgressReporter, JsonPrintsOneLinePerPercentEndingAtTotal) {
  CapturedStderr captured;
  const ProgressCallback report =
      MakeProgressReporter("json", "verify", "shard");
  for (uint64_t done = 0; done <= 400; ++done)
    EXPECT_TRUE(report({done, 400, done / 100}));
  const std::vector<nlohmann::json> lines = captured.JsonLines();
  ASSERT_EQ(lines.size(), 101u);  // 0 %, 1 %, ..., 100 %
  EXPECT_EQ(lines.front()["done"], 0);
  EXPECT_EQ(lines.back()["done"], 400);
  EXPECT_EQ(lines.back()["total"], 400);
  EXPECT_EQ(lines.back()["rejects"], 4);
  EXPECT_EQ(lines.back()["label"], "verify");
  EXPECT_EQ(lines.back()["unit"], "shards");
  EXPECT_TRUE(lines.back()["eta_seconds"].is_number());
}

TEST(ProgressReporter, NoneIsEmptyAndUnknownModesAreRefused) {
  EXPECT_FALSE(MakeProgressReporter("none", "x"));
  EXPECT_THROW(MakeProgressReporter("fancy", "x"), std::invalid_argument);
}

TEST(ProgressReporter, BarLineNamesTheUnitAndTheRejects) {
  CapturedStderr captured;
  const ProgressCallback report = MakeProgressReporter("bar", "synth", "frame");
  report({1, 1, 1});
  // Off a terminal (as here) a line per percent, the last with ETA 0s.
  EXPECT_NE(captured.Text().find("synth: [####################] 1/1 frames "
                                 "(100%)"),
            std::string::npos)
      << captured.Text();
  EXPECT_NE(captured.Text().find("ETA 0s, 1 rejected\n"), std::string::npos);
}

TEST(CommandProgress, TurnsACancelledLoopIntoInterruptedSayingHowFar) {
  const CommandProgress progress("none", "validate", "sample", "validated");
  const ProgressCallback callback = progress.Callback();
  EXPECT_TRUE(callback({3, 40, 0}));  // no signal pending
  EXPECT_EQ(progress.HowFar(), "3 of 40 samples validated");
  try {
    progress.Run([]() -> int { throw ProgressCancelled("3 of 40"); },
                 "; resume later");
    FAIL() << "no Interrupted";
  } catch (const Interrupted& e) {
    EXPECT_STREQ(e.what(), "3 of 40 samples validated; resume later");
  }
  EXPECT_EQ(progress.Run([] { return 7; }), 7);
}

}  // namespace
}  // namespace panconvert::tools
