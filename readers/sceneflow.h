#pragma once

// SceneFlow (FlyingThings3D and Monkaa): one reader of the native layout of
// the full release, parameterised by how scenes are nested (its synthetic
// generator: synth/sceneflow.h). docs/datasets/flyingthings3d.md,
// docs/datasets/monkaa.md.
//
//   FlyingThings3D  frames_{cleanpass,finalpass}/{TRAIN,TEST}/{A,B,C}/NNNN/
//                   {left,right}/FFFF.png, disparity/<same>/{left,right}/
//                   FFFF.pfm, optical_flow/<same>/{into_future,into_past}/
//                   {left,right}/OpticalFlowInto{Future,Past}_FFFF_{L,R}.pfm
//   Monkaa          the same below frames_*pass/<scene>/, disparity/<scene>/,
//                   optical_flow/<scene>/
//
// Optional, not part of the full release: disparity occlusion maps mirroring
// the disparity tree, disparity_occlusions/<scene>/{left,right}/FFFF.png
// (nonzero = the pixel has no match in the other view), and for
// FlyingThings3D the authors' exclusion list all_unused_files.txt.

#include "readers/reader.h"

namespace panconvert {

// Fixed SceneFlow intrinsics of the 960x540 renders (35 mm virtual lens):
// fx = fy = 1050 px, principal point (479.5, 269.5) in the integer-centre
// convention; stereo baseline 1 scene unit. Hard-coded by public loaders, not
// confirmed from the dataset page (see the docs).
inline constexpr double kSceneFlowFocalPx = 1050.0;
inline constexpr double kSceneFlowCx = 479.5;
inline constexpr double kSceneFlowCy = 269.5;
inline constexpr double kSceneFlowBaseline = 1.0;
inline constexpr int kSceneFlowWidth = 960;
inline constexpr int kSceneFlowHeight = 540;

const Reader& FlyingThings3DReader();
const Reader& MonkaaReader();

}  // namespace panconvert
