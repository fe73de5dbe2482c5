#include "core/camera.h"

#include <gtest/gtest.h>
