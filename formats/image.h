#pragma once

// Checked image decoding (PNG, JPEG, PPM/PGM, WebP) through OpenCV.
//
// OpenCV decodes a truncated JPEG into a full-size image without an error, so
// before decoding we walk each container ourselves: PNG chunks with their
// CRCs up to IEND, JPEG marker segments through the entropy-coded data to
// EOI, the PNM header against the payload size, and the RIFF size of WebP.
// The header's dimensions are checked (<= kMaxImageSide per side, decoded
// size justified by the file size) before OpenCV allocates anything. See
// docs/formats.md#images.

#include "formats/binary_io.h"
#include "formats/channel_order.h"

#include <opencv2/core.hpp>

#include <filesystem>
#include <string_view>

namespace panconvert {

enum class ImageCodec { kPng, kJpeg, kPnm, kWebp };

std::string_view ImageCodecName(ImageCodec codec);

struct ImageHeader {
  ImageCodec codec = ImageCodec::kPng;
  int width = 0;
  int height = 0;
  int channels = 0;   // as stored: 1 gray, 2 gray+alpha, 3 colour, 4 +alpha
  int bit_depth = 0;  // bits per sample as stored (1..16)
};

// Detects the codec from the signature; nullopt-free: throws FileError when
// the bytes are not one of the supported codecs.
ImageCodec DetectImageCodec(ByteSpan bytes, const std::filesystem::path& name);

// Validates the whole container (see above) and returns the header. Throws
// FileError("truncated ...", "bad CRC ...", ...) naming the file.
ImageHeader CheckImage(ByteSpan bytes, const std::filesystem::path& name);

// The header of a binary PPM that a shard stores as it is (KEY.img0.ppm):
// magic P6, maxval 255 and exactly width x height x 3 payload bytes after
// the header (nothing trailing, so the member holds the image and only the
// image). Throws FileError naming the file otherwise.
ImageHeader CheckStorablePpm(ByteSpan bytes, const std::filesystem::path& name);

// The header of bytes that CheckImage accepted before (the shard encoder's
// size check of images a reader already checked): for PNG the IHDR alone,
// without another CRC pass over the file; other codecs go through CheckImage.
// Throws FileError when the header is malformed.
ImageHeader ReadCheckedImageHeader(ByteSpan bytes,
                                   const std::filesystem::path& name);

// CheckImage, then the pixels of cv::imdecode(flags): the PNGs and JPEGs
// datasets use through our direct decoders (png_decode.h, jpeg_decode.h),
// the rest through OpenCV. Colour images come back in `order` (OpenCV's
// BGR(A) by default; the direct decoders write RGB(A) as they decode, other
// images are swapped after OpenCV); 16-bit PNGs keep 16 bits with
// IMREAD_UNCHANGED. Corrupt JPEG scan data is a FileError (jpeg_decode.h).
cv::Mat DecodeImage(ByteSpan bytes,
                    const std::filesystem::path& name,
                    int flags = -1 /* cv::IMREAD_UNCHANGED */,
                    ChannelOrder order = ChannelOrder::kBgr);
cv::Mat ReadImage(const std::filesystem::path& path,
                  int flags = -1 /* cv::IMREAD_UNCHANGED */,
                  ChannelOrder order = ChannelOrder::kBgr);

// PNG encoding with a fixed zlib level (deterministic bytes, no timestamps).
// Accepts CV_8U / CV_16U with 1, 3 or 4 channels (BGR order).
Bytes EncodePng(const cv::Mat& image, int compression_level = 6);
// PNG of a CV_8UC1 mask or label map: zlib level 1 with the run-length
// strategy (deterministic too; long runs make it several times faster than
// EncodePng's level 6 at about the same size). A mask valid everywhere is
// deflated once per size and its bytes reused (thread-safe).
Bytes EncodeMaskPng(const cv::Mat& mask);
void WritePng(const std::filesystem::path& path,
              const cv::Mat& image,
              int compression_level = 6);

// Binary PPM (P6, 3 channels, BGR input) or PGM (P5, 1 channel); 8 or 16 bit.
Bytes EncodePnm(const cv::Mat& image);

}  // namespace panconvert
