#include "core/depth_flow.h"
