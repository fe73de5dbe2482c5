#include "converters/sintel.h"

#include <gtest/gtest.h>

namespace panconvert {
namespace {

TEST(SintelReader, PlaceholderHasNoOpen) {
  EXPECT_EQ(SintelReader().open, nullptr);
}

}  // namespace
}  // namespace panconvert
