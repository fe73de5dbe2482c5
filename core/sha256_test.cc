#include "core/sha256.h"

#include <gtest/gtest.h>
