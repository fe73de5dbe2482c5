#include "core/flow_color.h"

#include <gtest/gtest.h>
