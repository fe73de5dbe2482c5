#include "formats/sintel.h"

#include "formats/flo.h"

#include <cstring>
#include <stdexcept>

namespace panconvert {

namespace fs = std::filesystem;

namespace {

void CheckTag(ByteReader& in, const std::string& what) {
  if (in.size() == 0)
    in.Fail("empty file, expected a Sintel " + what + " header");
  const uint32_t bits = in.U32LE(what + " tag");
  if (std::bit_cast<float>(bits) != kFloTag) {
    if (std::bit_cast<float>(__builtin_bswap32(bits)) == kFloTag) {
      in.Fail("wrong byte order: " + what + " tag is big-endian");
    }
    in.Fail("bad magic: expected " + what + " tag 202021.25 (\"PIEH\")");
  }
}

}  // namespace

cv::Mat ReadSintelDepth(ByteSpan bytes, const fs::path& name) {
  ByteReader in(bytes, name);
  CheckTag(in, ".dpt");
  const int64_t w = in.I32LE(".dpt width");
  const int64_t h = in.I32LE(".dpt height");
  CheckImageSize(name, w, h, ".dpt header");
  const uint64_t expected = 12 + 4 * static_cast<uint64_t>(w * h);
  if (bytes.size() != expected) {
    in.Fail(
        std::string(bytes.size() < expected ? "truncated" : "trailing data") +
        ": .dpt header declares " + std::to_string(w) + "x" +
        std::to_string(h) + " (" + std::to_string(expected) +
        " bytes), file has " + std::to_string(bytes.size()) + " bytes");
  }
  cv::Mat depth(static_cast<int>(h), static_cast<int>(w), CV_32FC1);
  std::memcpy(depth.data, bytes.data() + 12, 4 * static_cast<size_t>(w * h));
  return depth;
}

cv::Mat ReadSintelDepth(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  return ReadSintelDepth(bytes, path);
}

Bytes EncodeSintelDepth(const cv::Mat& depth) {
  if (depth.empty() || depth.type() != CV_32FC1) {
    throw std::invalid_argument("EncodeSintelDepth needs CV_32FC1");
  }
  Bytes out;
  AppendF32LE(out, kFloTag);
  AppendU32LE(out, static_cast<uint32_t>(depth.cols));
  AppendU32LE(out, static_cast<uint32_t>(depth.rows));
  for (int y = 0; y < depth.rows; ++y) {
    for (int x = 0; x < depth.cols; ++x)
      AppendF32LE(out, depth.at<float>(y, x));
  }
  return out;
}

SintelCamera ReadSintelCamera(ByteSpan bytes, const fs::path& name) {
  ByteReader in(bytes, name);
  CheckTag(in, ".cam");
  if (bytes.size() != 172) {
    in.Fail(std::string(bytes.size() < 172 ? "truncated" : "trailing data") +
            ": .cam must be 172 bytes (tag + 21 float64), file has " +
            std::to_string(bytes.size()));
  }
  SintelCamera camera;
  for (int i = 0; i < 9; ++i)
    camera.K(i / 3, i % 3) = in.F64LE(".cam intrinsics");
  for (int i = 0; i < 12; ++i) {
    camera.cam_from_world(i / 4, i % 4) = in.F64LE(".cam extrinsics");
  }
  if (!camera.K.allFinite() || !camera.cam_from_world.allFinite()) {
    in.Fail(".cam holds non-finite values");
  }
  return camera;
}

SintelCamera ReadSintelCamera(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  return ReadSintelCamera(bytes, path);
}

Bytes EncodeSintelCamera(const SintelCamera& camera) {
  Bytes out;
  AppendF32LE(out, kFloTag);
  for (int i = 0; i < 9; ++i) AppendF64LE(out, camera.K(i / 3, i % 3));
  for (int i = 0; i < 12; ++i)
    AppendF64LE(out, camera.cam_from_world(i / 4, i % 4));
  return out;
}

}  // namespace panconvert
