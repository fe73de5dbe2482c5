#pragma once

// Portable float map (.pfm): FlyingThings3D / Monkaa / Driving flow and
// disparity, Middlebury and ETH3D disparity.
//
// Layout: "PF" (3 channels) or "Pf" (1 channel), whitespace, width, height,
// whitespace, a scale whose sign gives the byte order (negative =
// little-endian, positive = big-endian; magnitude ignored), exactly one
// whitespace byte, then W*H*C float32 with rows stored bottom-to-top. The
// reader returns rows top-to-bottom, channels in file order (not BGR).
// FlyingThings3D flow is "PF" with a third channel of zeros. See
// docs/formats.md#pfm.

#include "core/types.h"
#include "formats/binary_io.h"

#include <filesystem>

namespace panconvert {

enum class PfmByteOrder { kLittleEndian, kBigEndian };

struct PfmHeader {
  int width = 0;
  int height = 0;
  int channels = 0;    // 1 or 3
  double scale = 0.0;  // as stored (sign = byte order)
  PfmByteOrder byte_order = PfmByteOrder::kLittleEndian;
  size_t data_offset = 0;
};

struct PfmImage {
  PfmHeader header;
  cv::Mat data;  // CV_32FC1 or CV_32FC3, top row first, host byte order
};

PfmHeader ReadPfmHeader(ByteSpan bytes, const std::filesystem::path& name);
PfmImage ReadPfm(ByteSpan bytes, const std::filesystem::path& name);
PfmImage ReadPfm(const std::filesystem::path& path);

// Flow from a "PF" file: channels 0, 1 = (u, v); the third channel is ignored.
// Invalid where u or v is not finite (such pixels get flow (0, 0)).
FlowField PfmToFlow(const PfmImage& image, const std::filesystem::path& name);
// The same straight from the file's bytes, in one pass (row flip, byte
// order, channel drop and mask together) without the 3-channel image.
FlowField DecodePfmFlow(ByteSpan bytes, const std::filesystem::path& name);
// The path forms read the file into a buffer kept per thread and reused.
FlowField ReadPfmFlow(const std::filesystem::path& path);

// Writes a CV_32FC1 ("Pf") or CV_32FC3 ("PF") image; a CV_32FC2 image is
// written as "PF" with a zero third channel (FlyingThings3D layout). Scale is
// written as -1 (little-endian) or 1 (big-endian).
Bytes EncodePfm(const cv::Mat& image,
                PfmByteOrder order = PfmByteOrder::kLittleEndian);
void WritePfm(const std::filesystem::path& path,
              const cv::Mat& image,
              PfmByteOrder order = PfmByteOrder::kLittleEndian);

}  // namespace panconvert
