#include "core/warp.h"
