#pragma once

// PLACEHOLDER (issue 10): the Middlebury2014 evaluation reader is being
// written.

#include "converters/dataset_reader.h"

namespace panconvert {

const DatasetReader& Middlebury2014Reader();

}  // namespace panconvert
