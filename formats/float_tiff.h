#pragma once

// Classic TIFF images of one float32 sample per pixel (Kubric's depth maps,
// as Blender and OpenCV write them), the header checked before OpenCV
// allocates anything. Throws FileError naming the path with the reason.

#include "formats/binary_io.h"

#include <opencv2/core.hpp>

#include <filesystem>

namespace panconvert {

// Width and height of the first image of `bytes`, checked to be one float32
// sample per pixel and to fit in `bytes` when uncompressed.
cv::Size Float32TiffSize(ByteSpan bytes, const std::filesystem::path& path);

// The image of `bytes` (CV_32FC1), which must be `size`.
cv::Mat DecodeFloat32Tiff(ByteSpan bytes,
                          const std::filesystem::path& path,
                          const cv::Size& size);

}  // namespace panconvert
