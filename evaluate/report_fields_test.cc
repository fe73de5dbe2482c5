#include "evaluate/report_fields.h"

#include <gtest/gtest.h>

#include <limits>

namespace panconvert {
namespace {

TEST(ReportFields, StringFieldFallsBackUnlessAString) {
  const nlohmann::json meta = {{"task", "stereo"}, {"count", 3}};
  EXPECT_EQ(StringField(meta, "task", "x"), "stereo");
  EXPECT_EQ(StringField(meta, "count", "x"), "x");
  EXPECT_EQ(StringField(meta, "missing", "x"), "x");
  EXPECT_EQ(StringField(nlohmann::json::array({"task"}), "task", "x"), "x");
}

TEST(ReportFields, NumberOrNullWritesNonFiniteAsNull) {
  EXPECT_EQ(NumberOrNull(1.5), nlohmann::json(1.5));
  EXPECT_TRUE(NumberOrNull(std::numeric_limits<double>::quiet_NaN()).is_null());
  EXPECT_TRUE(NumberOrNull(std::numeric_limits<double>::infinity()).is_null());
  EXPECT_TRUE(NumberOrNull(-std::numeric_limits<double>::infinity()).is_null());
}

}  // namespace
}  // namespace panconvert
