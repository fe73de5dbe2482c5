#pragma once

// Shared pieces of the `panconvert synth <dataset>` generators: the scene,
// smooth camera trajectories near its intended view, and image encoders that
// give the byte formats datasets ship (PNG, JPEG, PPM). Every generator
// renders with synth/ray_caster.h, so the ground truth it stores is
// exact up to the dataset's own quantisation.

#include "core/disparity.h"
#include "core/pose.h"
#include "formats/binary_io.h"
#include "synth/generator.h"
#include "synth/ray_caster.h"

#include <cstdint>
#include <filesystem>
#include <functional>
#include <vector>

namespace panconvert {

// The ray caster's demo scene (MakeDemoScene); one scene for every seed so
// that trajectories, not geometry, vary with the seed.
Scene MakeSynthScene(uint64_t seed);

struct SynthTrajectoryOptions {
  // Distance of the first eye from the demo view's eye (0, -3, -1.5) is 0;
  // each frame moves the eye by about `step` scene units along a direction
  // drawn from the seed and turns the view by about `turn_degrees`.
  double step = 0.04;
  double turn_degrees = 0.6;
  // Scales the whole trajectory away from the target (1 = the demo view).
  double distance_scale = 1.0;
};

// cam_from_world (OpenCV axes) of `frames` consecutive frames of a smooth
// trajectory, deterministic in (seed, sequence). Sequence s starts from a
// slightly different eye so sequences differ.
std::vector<Rigid3d> SynthTrajectory(
    uint64_t seed,
    int sequence,
    int frames,
    const SynthTrajectoryOptions& options = {});

// The uint16 disparity codes of KITTI (scale 256) and CREStereo (scale 32):
// round(scale d) of `reference`'s disparity (d = -u of the left view's flow
// to the right, +u of the right view's) wherever `keep` accepts the pixel's
// correspondence status and the code lies in [1, 65535]; 0 elsewhere.
cv::Mat QuantisedDisparityCodes(
    const StereoResult& stereo,
    StereoReference reference,
    double scale,
    const std::function<bool(CorrespondenceStatus)>& keep);

// Progress over every frame of every sequence (options.sequences x
// options.frames): what most generators count.
SynthFrames SynthSequenceFrames(const SynthOptions& options);

// The stereo rig of one frame: `camera` for both eyes, the left one at
// `left_from_world`, the right one `baseline` to its right.
StereoRig SynthStereoRig(const PinholeCamera& camera,
                         const Rigid3d& left_from_world,
                         double baseline);

// JPEG with a fixed quality and no metadata (deterministic bytes for a given
// libjpeg); `image` CV_8UC3 BGR.
Bytes EncodeJpeg(const cv::Mat& image, int quality = 95);

// Middlebury 2014 / ETH3D ground truth of one view of a synthetic rig:
// disparity PFM holding the value where the correspondence lands in the
// other view (mask 255 where visible, 128 where occluded or out of view),
// +inf and mask 0 elsewhere; `reference` says which view's disparity.
void WriteMiddleburyStyleGroundTruth(const StereoResult& stereo,
                                     StereoReference reference,
                                     const std::filesystem::path& pfm,
                                     const std::filesystem::path& mask_png);

// The Middlebury-style calib.txt of a synthetic rig: cam0 = cam1 = K,
// doffs 0 (the rig shares K), baseline in mm, the image size and `ndisp`.
// Throws FileError when it cannot be written.
void WriteSynthMiddleburyCalib(const std::filesystem::path& path,
                               const StereoRig& rig,
                               int ndisp);

// float32 disparity `scale` d of every pixel whose ray hits the scene
// (visible, occluded or out of view in the other camera alike), d = -u of
// the left view's flow to the right and +u of the right view's; 0 where the
// ray hits nothing.
cv::Mat HitDisparity(const StereoResult& stereo,
                     StereoReference reference,
                     double scale = 1.0);

}  // namespace panconvert
