#pragma once

// The synthetic TartanAir layout (readers/tartanair.h): rendered stereo
// trajectories raycastdemo/<Easy|Hard>/PNNN with image_left/right PNG,
// depth_left/right .npy, pose_left/right.txt and left-camera flow + mask.

#include "synth/generator.h"
#include "synth/synth_scene.h"

namespace panconvert {

void SynthTartanAir(const SynthOptions& options);

// The camera motion `synth tartanair` uses between frames (0.25 m and 2
// degrees per frame), for tests that recompute the exact trajectory.
SynthTrajectoryOptions TartanAirSynthMotion();

}  // namespace panconvert
