#pragma once

// PLACEHOLDER (issue 10): the KITTI 2012 / 2015 evaluation readers are being
// written.

#include "converters/dataset_reader.h"

namespace panconvert {

const DatasetReader& Kitti2012Reader();
const DatasetReader& Kitti2015Reader();

}  // namespace panconvert
