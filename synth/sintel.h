#pragma once

// The synthetic MPI Sintel training layout (readers/sintel.h): clean and
// final frames, dense .flo flow with occlusion and (empty) invalid masks per
// scene, scenes named after the real training scenes (at most 6).

#include "synth/generator.h"

namespace panconvert {

void SynthSintel(const SynthOptions& options);

}  // namespace panconvert
