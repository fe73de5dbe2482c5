#include "converters/dataset_registry.h"
