#include "core/warp.h"

#include <gtest/gtest.h>
