#include "core/depth_flow.h"

#include <gtest/gtest.h>
