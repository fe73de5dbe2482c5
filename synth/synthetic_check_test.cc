#include "synth/synthetic_check.h"

#include <gtest/gtest.h>

namespace panconvert {
namespace {

TEST(RunSyntheticCheck, Nominal) {
  const SyntheticCheckSummary summary = RunSyntheticCheck({});
  EXPECT_TRUE(summary.AllPassed()) << summary.BriefReport();
  EXPECT_EQ(summary.cases.size(), 6u);
  for (const SyntheticCheckCase& c : summary.cases) {
    EXPECT_GT(c.valid_both, c.pixels / 4) << c.name;
  }
  EXPECT_EQ(summary.image0.size(), cv::Size(640, 480));
}

TEST(RunSyntheticCheck, FailsWhenTheBarIsImpossible) {
  // The check must be able to fail: the float32 kernels cannot reach 1e-12 px.
  SyntheticCheckOptions options;
  options.width = 64;
  options.height = 48;
  options.max_flow_error_px = 1e-12;
  EXPECT_FALSE(RunSyntheticCheck(options).AllPassed());
}

TEST(RunSyntheticCheck, RejectsTinyImages) {
  SyntheticCheckOptions options;
  options.width = 4;
  EXPECT_THROW(RunSyntheticCheck(options), std::invalid_argument);
}

}  // namespace
}  // namespace panconvert
