#include "converters/dynamic_replica.h"

#include <gtest/gtest.h>

namespace panconvert {
namespace {

TEST(DynamicReplicaReader, PlaceholderHasNoOpen) {
  EXPECT_EQ(DynamicReplicaReader().open, nullptr);
}

}  // namespace
}  // namespace panconvert
