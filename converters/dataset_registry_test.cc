#include "converters/dataset_registry.h"

#include <gtest/gtest.h>
