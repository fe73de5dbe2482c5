#include "converters/autoflow.h"

#include <gtest/gtest.h>

namespace panconvert {
namespace {

TEST(AutoFlowReader, PlaceholderHasNoOpen) {
  EXPECT_EQ(AutoFlowReader().open, nullptr);
}

}  // namespace
}  // namespace panconvert
