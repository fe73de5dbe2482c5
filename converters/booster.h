#pragma once

// Booster as an evaluation reader (docs/datasets/booster.md). Placeholder: the
// reader is being written (issue 10); open == nullptr keeps it out of the
// registry.

#include "converters/dataset_reader.h"

namespace panconvert {

const DatasetReader& BoosterReader();

}  // namespace panconvert
