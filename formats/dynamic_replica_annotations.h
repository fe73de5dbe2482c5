#pragma once

// Dynamic Replica's annotation index <split>/frame_annotations_<split>.jgz
// (facebookresearch/dynamic_stereo): a gzip'd JSON list of PyTorch3D
// Implicitron FrameAnnotation records, one per frame and camera, with the
// paths of the frame's image, depth, flows and masks relative to the split
// folder and its PyTorch3D viewpoint (NDC intrinsics, R / T).

#include "core/camera.h"
#include "core/pose.h"
#include "core/types.h"
#include "formats/binary_io.h"

#include <opencv2/core.hpp>

#include <cstddef>
#include <filesystem>
#include <map>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace panconvert {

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
PinholeCamera PinholeFromPyTorch3DNdc(const Vector2d& focal_length,
                                      const Vector2d& principal_point,
                                      std::string_view intrinsics_format,
                                      int width,
                                      int height);

// One FrameAnnotation record, its paths resolved against the split folder
// and its viewpoint converted to OpenCV conventions.
struct DynamicReplicaFrame {
  size_t index = 0;  // position in the index, for messages
  std::string sequence;
  std::string camera_name;  // "left" / "right"
  int frame = 0;
  std::filesystem::path image;
  cv::Size size;                // image.size
  std::filesystem::path depth;  // empty when the record has none
  double depth_scale = 1.0;     // depth.scale_adjustment
  PinholeCamera camera;         // from the viewpoint
  Rigid3d cam_from_world;       // from the viewpoint
  bool has_viewpoint = false;
  // Empty when the record has none.
  std::filesystem::path flow_forward, flow_forward_mask;
  std::filesystem::path flow_backward, flow_backward_mask;
};

// (sequence, camera name) -> its records sorted by frame number.
using DynamicReplicaSequences = std::map<std::pair<std::string, std::string>,
                                         std::vector<DynamicReplicaFrame>>;

// Reads the annotation index `index` (gzip or zlib JSON; concatenated gzip
// members are one stream, as to Python's gzip module), resolving record
// paths against `split_dir`. Throws FileError naming `index` for a corrupt
// or truncated stream, a stream decompressing to more than 4 GiB, invalid
// JSON, a record that misses a field, holds a wrong type, an implausible
// image size, a path leaving the split folder or a viewpoint that is not a
// camera, and two records of one sequence, frame and camera.
DynamicReplicaSequences ReadDynamicReplicaAnnotations(
    const std::filesystem::path& index, const std::filesystem::path& split_dir);

// `text` gzip-compressed with a zero mtime (deterministic bytes), as the
// index ships. Throws std::runtime_error when zlib fails.
Bytes GzipText(const std::string& text);

}  // namespace panconvert
