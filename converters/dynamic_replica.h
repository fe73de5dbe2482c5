#pragma once

// PLACEHOLDER (issue 8): the DynamicReplica reader is being written.

#include "converters/dataset_reader.h"

namespace panconvert {

const DatasetReader& DynamicReplicaReader();

}  // namespace panconvert
