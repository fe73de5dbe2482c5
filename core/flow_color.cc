#include "core/flow_color.h"
