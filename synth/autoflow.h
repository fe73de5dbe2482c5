#pragma once

// The synthetic AutoFlow layout (readers/autoflow.h): independent pairs
// static_40k_png_<k>_of_4/<sample>/im0.png, im1.png, dense float32
// forward.flo over the first two parts, and a validation list in ptlflow's
// AutoFlow_val.txt format at the root.

#include "synth/generator.h"

namespace panconvert {

void SynthAutoFlow(const SynthOptions& options);

}  // namespace panconvert
