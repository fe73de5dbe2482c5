#include "converters/kitti.h"

#include <gtest/gtest.h>

namespace panconvert {
namespace {

TEST(KittiReader, PlaceholderHasNoOpen) {
  EXPECT_EQ(Kitti2015Reader().open, nullptr);
}

}  // namespace
}  // namespace panconvert
