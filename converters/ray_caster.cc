#include "converters/ray_caster.h"
