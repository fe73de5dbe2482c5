#include "core/metrics.h"

#include <gtest/gtest.h>
