#pragma once

// The synthetic ETH3D two-view training layout (readers/eth3d.h): grey
// rectified pairs, disp0GT.pfm + mask0nocc.png in two_view_training_gt/ and
// a Middlebury-style calib.txt per scene.

#include "synth/generator.h"

namespace panconvert {

void SynthEth3d(const SynthOptions& options);

}  // namespace panconvert
