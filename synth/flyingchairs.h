#pragma once

// The synthetic FlyingChairs layout (readers/flyingchairs.h): independent
// pairs data/NNNNN_img1.ppm, _img2.ppm, dense float32 NNNNN_flow.flo and the
// authors' split file FlyingChairs_train_val.txt at the root.

#include "synth/generator.h"

namespace panconvert {

void SynthFlyingChairs(const SynthOptions& options);

}  // namespace panconvert
