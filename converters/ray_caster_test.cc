#include "converters/ray_caster.h"

#include <gtest/gtest.h>
