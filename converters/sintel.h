#pragma once

// PLACEHOLDER (issue 10): the Sintel evaluation reader is being written.

#include "converters/dataset_reader.h"

namespace panconvert {

const DatasetReader& SintelReader();

}  // namespace panconvert
