#include "core/disparity.h"

#include <gtest/gtest.h>
