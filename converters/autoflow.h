#pragma once

// PLACEHOLDER (issue 8): the AutoFlow reader is being written.

#include "converters/dataset_reader.h"

namespace panconvert {

const DatasetReader& AutoFlowReader();

}  // namespace panconvert
