#pragma once

// The synthetic Dynamic Replica layout (readers/dynamic_replica.h): one
// "valid" split of rectified stereo sequences, PNG images, float16-in-PNG
// depth and flows with their masks, and the gzip'd frame annotation index
// with PyTorch3D viewpoints.

#include "synth/generator.h"
#include "synth/synth_scene.h"

namespace panconvert {

void SynthDynamicReplica(const SynthOptions& options);

// The generator's camera motion per frame: large enough that posed pairs of
// neighbouring frames fall inside the default covisibility range.
SynthTrajectoryOptions DynamicReplicaSynthMotion();

}  // namespace panconvert
