#include "converters/cvo.h"

#include <gtest/gtest.h>

namespace panconvert {
namespace {

TEST(CvoReader, PlaceholderHasNoOpen) { EXPECT_EQ(CvoReader().open, nullptr); }

}  // namespace
}  // namespace panconvert
