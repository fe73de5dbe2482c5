#pragma once

// The synthetic Hypersim layout (readers/hypersim.h): ai_001_NNN scenes of
// one camera trajectory each, float16 distance maps, keyframe pose HDF5s,
// tonemap JPEGs, the per-scene camera table (even scenes tilt-shifted) and
// the official split file.

#include "synth/generator.h"

namespace panconvert {

void SynthHypersim(const SynthOptions& options);

}  // namespace panconvert
