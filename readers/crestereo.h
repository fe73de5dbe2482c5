#pragma once

// CREStereo synthetic stereo dataset (Li et al., CVPR 2022): reader of the
// native layout (docs/datasets/crestereo.md); its generator is
// synth/crestereo.h.
//
//   stereo_trainset/crestereo/{tree,shapenet,reflective,hole}/
//       <prefix>_left.jpg, <prefix>_right.jpg,
//       <prefix>_left.disp.png, <prefix>_right.disp.png
//
// Disparity: uint16 PNG, d = value / 32 px, 0 = no disparity; both views'
// maps are positive. --root is the crestereo folder (or stereo_trainset
// above it); --split is a subset name; --camera left|right picks the
// reference view (img0). Stereo both directions.

#include "readers/reader.h"

namespace panconvert {

const Reader& CreStereoReader();

}  // namespace panconvert
