#pragma once

// MPI Sintel depth (.dpt) and camera (.cam) files (the depth/camera add-on).
//
//  .dpt: float32 tag 202021.25, int32 width, int32 height, then W*H float32
//        depth values, row-major, little-endian. Size must be 12 + 4*W*H.
//  .cam: float32 tag 202021.25, then 9 float64 (intrinsic matrix M,
//        row-major) and 12 float64 (3x4 extrinsic N, row-major) with
//        x = M N X, i.e. N = cam_from_world. Size must be 4 + 21*8 = 172.
// See docs/formats.md#sintel-dpt-and-cam.

#include "core/types.h"
#include "formats/binary_io.h"

#include <filesystem>

namespace panconvert {

struct SintelCamera {
  Matrix3d K = Matrix3d::Identity();
  Matrix3x4d cam_from_world = Matrix3x4d::Zero();
};

cv::Mat ReadSintelDepth(ByteSpan bytes, const std::filesystem::path& name);
cv::Mat ReadSintelDepth(const std::filesystem::path& path);
Bytes EncodeSintelDepth(const cv::Mat& depth);  // CV_32FC1

SintelCamera ReadSintelCamera(ByteSpan bytes,
                              const std::filesystem::path& name);
SintelCamera ReadSintelCamera(const std::filesystem::path& path);
Bytes EncodeSintelCamera(const SintelCamera& camera);

}  // namespace panconvert
