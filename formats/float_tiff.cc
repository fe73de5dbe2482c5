#include "formats/float_tiff.h"

#include "formats/file_error.h"

#include <opencv2/imgcodecs.hpp>

#include <cstdint>
#include <string>

namespace panconvert {
namespace {

// Width and height of a classic TIFF's first image, checked to be one
// float32 sample per pixel, before OpenCV allocates anything.
struct TiffInfo {
  int width = 0;
  int height = 0;
  int compression = 1;
};

TiffInfo ReadTiffInfo(ByteSpan bytes, const std::filesystem::path& path) {
  if (bytes.size() < 8) throw FileError(path, "truncated TIFF header");
  const bool little = bytes[0] == 'I' && bytes[1] == 'I';
  const bool big = bytes[0] == 'M' && bytes[1] == 'M';
  if (!little && !big) throw FileError(path, "not a TIFF file");
  auto u16 = [&](size_t at) -> uint32_t {
    if (at + 2 > bytes.size()) throw FileError(path, "truncated TIFF");
    return little ? bytes[at] | (bytes[at + 1] << 8)
                  : (bytes[at] << 8) | bytes[at + 1];
  };
  auto u32 = [&](size_t at) -> uint32_t {
    if (at + 4 > bytes.size()) throw FileError(path, "truncated TIFF");
    return little ? uint32_t{bytes[at]} | uint32_t{bytes[at + 1]} << 8 |
                        uint32_t{bytes[at + 2]} << 16 |
                        uint32_t{bytes[at + 3]} << 24
                  : uint32_t{bytes[at]} << 24 | uint32_t{bytes[at + 1]} << 16 |
                        uint32_t{bytes[at + 2]} << 8 | uint32_t{bytes[at + 3]};
  };
  if (u16(2) != 42) {
    throw FileError(path, "not a classic TIFF (BigTIFF is not supported)");
  }
  const uint32_t ifd = u32(4);
  const uint32_t count = u16(ifd);
  TiffInfo info;
  uint32_t bits = 0, samples = 1, format = 1;
  for (uint32_t i = 0; i < count; ++i) {
    const size_t at = size_t{ifd} + 2 + 12 * size_t{i};
    const uint32_t tag = u16(at);
    const uint32_t type = u16(at + 2);
    // SHORT values sit in the first two bytes of the value field.
    const uint32_t value = type == 3 ? u16(at + 8) : u32(at + 8);
    switch (tag) {
      case 256:
        info.width = static_cast<int>(std::min(value, 1u << 30));
        break;
      case 257:
        info.height = static_cast<int>(std::min(value, 1u << 30));
        break;
      case 258:
        bits = value;
        break;
      case 259:
        info.compression = static_cast<int>(value);
        break;
      case 277:
        samples = value;
        break;
      case 339:
        format = value;
        break;
      default:
        break;
    }
  }
  if (bits != 32 || samples != 1 || format != 3) {
    throw FileError(path,
                    "Kubric depth must be a one-channel float32 TIFF, file "
                    "has " +
                        std::to_string(samples) + " sample(s) of " +
                        std::to_string(bits) + " bits, sample format " +
                        std::to_string(format));
  }
  if (info.compression == 1 &&
      bytes.size() < uint64_t{4} * info.width * info.height) {
    throw FileError(path,
                    "truncated TIFF: " + std::to_string(bytes.size()) +
                        " bytes for " + std::to_string(info.width) + "x" +
                        std::to_string(info.height) + " float32 samples");
  }
  return info;
}

}  // namespace

cv::Size Float32TiffSize(ByteSpan bytes, const std::filesystem::path& path) {
  const TiffInfo info = ReadTiffInfo(bytes, path);
  return {info.width, info.height};
}

cv::Mat DecodeFloat32Tiff(ByteSpan bytes,
                          const std::filesystem::path& path,
                          const cv::Size& size) {
  cv::Mat depth;
  try {
    depth = cv::imdecode(cv::Mat(1,
                                 static_cast<int>(bytes.size()),
                                 CV_8UC1,
                                 const_cast<uint8_t*>(bytes.data())),
                         cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw FileError(path, std::string("corrupt TIFF: ") + e.what());
  }
  if (depth.empty() || depth.type() != CV_32FC1 || depth.size() != size) {
    throw FileError(path, "corrupt or truncated float32 TIFF");
  }
  return depth;
}

}  // namespace panconvert
