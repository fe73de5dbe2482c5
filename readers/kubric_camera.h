#pragma once

// Kubric's camera as a video's metadata.json states it, and the pinhole it
// is at the images' resolution.

#include "core/camera.h"
#include "core/pose.h"

#include <opencv2/core.hpp>

#include <filesystem>
#include <vector>

namespace panconvert {

struct KubricCamera {
  double focal_length = 0.0;            // mm
  double sensor_width = 0.0;            // mm
  std::vector<Rigid3d> cam_from_world;  // OpenCV axes, one per frame
};

// metadata.json "camera": focal_length, sensor_width, positions (N x 3) and
// quaternions (N x 4, w x y z): c2w in Blender camera axes (x right, y up,
// looking along -z; kubric/core/cameras.py, kubric/core/objects.py).
// Throws FileError naming `path` for a missing or malformed camera.
KubricCamera ReadKubricCamera(const std::filesystem::path& path);

// The same camera from its values (the TFDS form stores them as float
// lists): positions N x 3 and quaternions N x 4 (w, x, y, z) row-major.
// Throws FileError naming `name` for counts that do not match, non-finite
// or non-positive focal length / sensor width, non-finite positions and
// degenerate quaternions.
KubricCamera KubricCameraFromValues(double focal_length,
                                    double sensor_width,
                                    const std::vector<double>& positions,
                                    const std::vector<double>& quaternions,
                                    const std::filesystem::path& name);

// fx = fy = focal_length / sensor_width * W (the sensor height follows the
// aspect ratio), principal point at the image centre: Kubric's pixel centres
// are at (i + 0.5) / W of the unit image (cameras.py z_to_depth), i.e.
// cx = (W - 1) / 2 in the integer-centre convention of DESIGN.md §2.
PinholeCamera PixelCamera(const KubricCamera& camera, const cv::Size& size);

}  // namespace panconvert
