#include "core/random.h"

#include <gtest/gtest.h>
