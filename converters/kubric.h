#pragma once

// PLACEHOLDER (issue 8): the Kubric reader is being written.

#include "converters/dataset_reader.h"

namespace panconvert {

const DatasetReader& KubricReader();

}  // namespace panconvert
