#pragma once

// Dynamic Replica (facebookresearch/dynamic_stereo): stereo video sequences
// indexed by <root>/<split>/frame_annotations_<split>.jgz (gzip JSON, one
// PyTorch3D Implicitron FrameAnnotation per frame and camera). Depth and flow
// are 16-bit PNGs holding IEEE float16 bits; cameras are PyTorch3D cameras
// with NDC intrinsics. See docs/datasets/dynamic_replica.md.

#include "core/camera.h"
#include "core/types.h"
#include "readers/legacy_reader.h"
#include "synth/synth_scene.h"

#include <string_view>

namespace panconvert {

const DatasetReader& DynamicReplicaReader();

// The generator's camera motion per frame: large enough that posed pairs of
// neighbouring frames fall inside the default covisibility range.
SynthTrajectoryOptions DynamicReplicaSynthMotion();

// PyTorch3D NDC intrinsics (ViewpointAnnotation focal_length,
// principal_point, intrinsics_format) of a width x height image as a pinhole
// camera in the integer-centre convention of DESIGN.md §2.
//
// The authors' loader (_get_pytorch3d_camera) and PyTorch3D's
// opencv_from_cameras_projection give f_px = f_ndc s and c_px = (W/2, H/2) -
// p_ndc s with s = min(W, H) / 2 for "ndc_isotropic" and s = (W/2, H/2) per
// axis for "ndc_norm_image_bounds". Those pixel coordinates are PyTorch3D's
// screen space, where the rasteriser puts the centre of pixel column i at
// x = i + 0.5 (PixToNonSquareNdc); in our convention that centre is at x = i,
// so cx = W/2 - p_x s - 0.5 (and the same for y).
//
// Throws std::invalid_argument for an unknown format, non-positive sizes or
// non-finite / non-positive focal lengths.
//
// Belongs in core/camera.h (a named conversion from a native convention);
// kept here until the lead moves it.
PinholeCamera PinholeFromPyTorch3DNdc(const Vector2d& focal_length,
                                      const Vector2d& principal_point,
                                      std::string_view intrinsics_format,
                                      int width,
                                      int height);

}  // namespace panconvert
