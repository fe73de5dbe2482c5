#include "core/disparity.h"
