#pragma once

// Dynamic Replica (facebookresearch/dynamic_stereo): stereo video sequences
// indexed by <root>/<split>/frame_annotations_<split>.jgz (gzip JSON, one
// PyTorch3D Implicitron FrameAnnotation per frame and camera; parsed by
// formats/dynamic_replica_annotations.h). Depth and flow are 16-bit PNGs
// holding IEEE float16 bits; cameras are PyTorch3D cameras with NDC
// intrinsics. See docs/datasets/dynamic_replica.md.

#include "readers/reader.h"

namespace panconvert {

const Reader& DynamicReplicaReader();

}  // namespace panconvert
