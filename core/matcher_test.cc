#include "core/matcher.h"

#include <gtest/gtest.h>

// PLACEHOLDER (issue 10).
TEST(Matcher, Placeholder) { SUCCEED(); }
