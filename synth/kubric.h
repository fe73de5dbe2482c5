#pragma once

// The synthetic Kubric layout (readers/kubric.h): per video folder
// rgba_NNNNN.png, forward_flow_ / backward_flow_NNNNN.png with
// data_ranges.json, depth_NNNNN.tiff distance and metadata.json (camera,
// per-frame Blender c2w). Odd videos store normalised flow units, even ones
// pixels.

#include "synth/generator.h"

namespace panconvert {

void SynthKubric(const SynthOptions& options);

}  // namespace panconvert
