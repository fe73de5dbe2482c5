#pragma once

// The synthetic Spring train layout (readers/spring.h) at a small image size:
// left / right frames, dense FW / BW flow and both views' disparity as
// 2x-resolution HDF5 (.flo5 / .dsp5), cam_data/intrinsics.txt per scene.

#include "synth/generator.h"

namespace panconvert {

void SynthSpring(const SynthOptions& options);

}  // namespace panconvert
