#pragma once

// PLACEHOLDER (issue 10): the Eth3d evaluation reader is being written.

#include "converters/dataset_reader.h"

namespace panconvert {

const DatasetReader& Eth3dReader();

}  // namespace panconvert
