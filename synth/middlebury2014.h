#pragma once

// The synthetic MiddEval3 training layout (readers/middlebury2014.h) at
// quarter resolution: trainingQ/<Scene>/ with both views' disparity PFMs,
// masks and a calib.txt per scene.

#include "synth/generator.h"

namespace panconvert {

void SynthMiddlebury2014(const SynthOptions& options);

}  // namespace panconvert
