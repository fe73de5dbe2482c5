#pragma once

// OpenEXR images (float and half channels) through the OpenEXR 3.1 library,
// kept private to formats/. Channels are read in their stored type: HALF
// channels as 16-bit patterns widened by our HalfToFloat, FLOAT as float32,
// UINT as uint32. The data window must be <= kMaxImageSide per side (also
// enforced inside the library through Imf::Header::setMaxImageSize) and the
// decoded size justified by the file size. Subsampled channels are refused.
// See docs/formats.md#exr.

#include "formats/binary_io.h"

#include <opencv2/core.hpp>

#include <filesystem>
#include <string>
#include <vector>

namespace panconvert {

enum class ExrPixelType { kUInt, kHalf, kFloat };

struct ExrChannel {
  std::string name;
  ExrPixelType type = ExrPixelType::kFloat;
  // CV_32FC1 for kHalf / kFloat (half widened exactly), CV_32SC1 holding the
  // uint32 bit patterns for kUInt.
  cv::Mat values;
};

struct ExrImage {
  int width = 0;
  int height = 0;
  std::vector<ExrChannel> channels;  // sorted by name, as OpenEXR stores them

  // nullptr when absent.
  const ExrChannel* Find(const std::string& name) const;
};

ExrImage ReadExr(ByteSpan bytes, const std::filesystem::path& name);
ExrImage ReadExr(const std::filesystem::path& path);

// Writes every channel (ZIP compression, scanlines) with its type; kHalf
// values are narrowed with FloatToHalf. Throws std::invalid_argument on
// mismatched channel sizes.
Bytes EncodeExr(const ExrImage& image);

}  // namespace panconvert
