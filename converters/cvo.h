#pragma once

// PLACEHOLDER (issue 8): the Cvo reader is being written.

#include "converters/dataset_reader.h"

namespace panconvert {

const DatasetReader& CvoReader();

}  // namespace panconvert
