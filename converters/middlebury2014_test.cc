#include "converters/middlebury2014.h"

#include <gtest/gtest.h>

namespace panconvert {
namespace {

TEST(Middlebury2014Reader, PlaceholderHasNoOpen) {
  EXPECT_EQ(Middlebury2014Reader().open, nullptr);
}

}  // namespace
}  // namespace panconvert
