#include "core/augment.h"
