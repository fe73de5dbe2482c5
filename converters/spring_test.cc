#include "converters/spring.h"

#include <gtest/gtest.h>

namespace panconvert {
namespace {

TEST(SpringReader, NotAttachedYet) { EXPECT_EQ(SpringReader().open, nullptr); }

}  // namespace
}  // namespace panconvert
