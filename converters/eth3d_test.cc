#include "converters/eth3d.h"

#include <gtest/gtest.h>

namespace panconvert {
namespace {

TEST(Eth3dReader, PlaceholderHasNoOpen) {
  EXPECT_EQ(Eth3dReader().open, nullptr);
}

}  // namespace
}  // namespace panconvert
