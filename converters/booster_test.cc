#include "converters/booster.h"

#include <gtest/gtest.h>

namespace panconvert {
namespace {

TEST(BoosterReader, NotAttachedYet) {
  EXPECT_EQ(BoosterReader().open, nullptr);
}

}  // namespace
}  // namespace panconvert
