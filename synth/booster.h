#pragma once

// The synthetic Booster train/balanced layout (readers/booster.h): scenes of
// one static view under two illuminations, camera_00 / camera_02 images,
// disp_00.npy / disp_02.npy, mask_00.png and calib_00-02.xml.

#include "synth/generator.h"

namespace panconvert {

void SynthBooster(const SynthOptions& options);

}  // namespace panconvert
