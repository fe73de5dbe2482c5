#pragma once

// Spring as an evaluation reader (docs/datasets/spring.md). Placeholder: the
// reader is being written (issue 10); open == nullptr keeps it out of the
// registry.

#include "converters/dataset_reader.h"

namespace panconvert {

const DatasetReader& SpringReader();

}  // namespace panconvert
