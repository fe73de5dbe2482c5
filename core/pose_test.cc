#include "core/pose.h"

#include <gtest/gtest.h>
