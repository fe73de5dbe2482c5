#include "converters/kubric.h"

#include <gtest/gtest.h>

namespace panconvert {
namespace {

TEST(KubricReader, PlaceholderHasNoOpen) {
  EXPECT_EQ(KubricReader().open, nullptr);
}

}  // namespace
}  // namespace panconvert
