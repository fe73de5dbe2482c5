#pragma once

// The synthetic Virtual KITTI 2 layout (readers/vkitti2.h): per-tarball
// folders vkitti_2.0.3_{rgb,depth,forwardFlow,backwardFlow,textgt} with
// stereo JPG frames, depth PNG (cm), flow PNGs and intrinsic.txt /
// extrinsic.txt for each scene/variation.

#include "synth/generator.h"
#include "synth/synth_scene.h"

namespace panconvert {

void SynthVkitti2(const SynthOptions& options);

// The camera motion `synth vkitti2` uses between frames (0.25 m and 2
// degrees per frame), for tests that recompute the exact trajectory.
SynthTrajectoryOptions Vkitti2SynthMotion();

}  // namespace panconvert
