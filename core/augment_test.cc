#include "core/augment.h"

#include <gtest/gtest.h>
