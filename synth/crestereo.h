#pragma once

// The synthetic CREStereo layout (readers/crestereo.h): rectified pairs
// <subset>/<uuid>_left.jpg, _right.jpg with dense uint16 disparity PNGs
// (value / 32 px) of both views, the pairs dealt over the four subsets.

#include "synth/generator.h"

namespace panconvert {

void SynthCreStereo(const SynthOptions& options);

}  // namespace panconvert
