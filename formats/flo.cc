#include "formats/flo.h"

#include <cmath>
#include <cstring>
#include <stdexcept>

namespace panconvert {

namespace fs = std::filesystem;

void CheckFlowField(const FlowField& flow) {
  if (flow.flow.empty() || flow.flow.type() != CV_32FC2) {
    throw std::invalid_argument("FlowField.flow must be a non-empty CV_32FC2");
  }
  if (!flow.valid.empty() &&
      (flow.valid.type() != CV_8UC1 || flow.valid.size() != flow.flow.size())) {
    throw std::invalid_argument(
        "FlowField.valid must be CV_8UC1 of the flow's size");
  }
}

FloHeader ReadFloHeader(ByteSpan bytes, const fs::path& name) {
  ByteReader in(bytes, name);
  if (bytes.empty()) in.Fail("empty file, expected a .flo header");
  const uint32_t tag_bits = in.U32LE(".flo tag");
  const float tag = std::bit_cast<float>(tag_bits);
  if (tag != kFloTag) {
    if (std::bit_cast<float>(__builtin_bswap32(tag_bits)) == kFloTag) {
      in.Fail(
          "wrong byte order: .flo tag is big-endian, the format is "
          "little-endian");
    }
    in.Fail("bad magic: expected .flo tag 202021.25 (\"PIEH\")");
  }
  const int64_t width = in.I32LE(".flo width");
  const int64_t height = in.I32LE(".flo height");
  CheckImageSize(name, width, height, ".flo header");
  const uint64_t expected = 12 + 8 * static_cast<uint64_t>(width * height);
  if (bytes.size() != expected) {
    in.Fail(
        std::string(bytes.size() < expected ? "truncated" : "trailing data") +
        ": .flo header declares " + std::to_string(width) + "x" +
        std::to_string(height) + " (" + std::to_string(expected) +
        " bytes), file has " + std::to_string(bytes.size()) + " bytes");
  }
  return {static_cast<int>(width), static_cast<int>(height)};
}

FlowField ReadFlo(ByteSpan bytes, const fs::path& name) {
  const FloHeader header = ReadFloHeader(bytes, name);
  FlowField out;
  out.flow.create(header.height, header.width, CV_32FC2);
  out.valid.create(header.height, header.width, CV_8UC1);
  const uint8_t* src = bytes.data() + 12;
  for (int y = 0; y < header.height; ++y) {
    cv::Vec2f* flow_row = out.flow.ptr<cv::Vec2f>(y);
    uint8_t* valid_row = out.valid.ptr<uint8_t>(y);
    std::memcpy(static_cast<void*>(flow_row),
                src,
                8 * static_cast<size_t>(header.width));
    src += 8 * static_cast<size_t>(header.width);
    for (int x = 0; x < header.width; ++x) {
      const float u = flow_row[x][0];
      const float v = flow_row[x][1];
      // NaN fails both comparisons, so !(|u| <= t) also catches it.
      const bool unknown = !(std::fabs(u) <= kFloUnknownThreshold) ||
                           !(std::fabs(v) <= kFloUnknownThreshold);
      if (unknown) flow_row[x] = cv::Vec2f(0.f, 0.f);
      valid_row[x] = unknown ? kInvalid : kValid;
    }
  }
  return out;
}

FlowField ReadFlo(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  return ReadFlo(bytes, path);
}

Bytes EncodeFlo(const FlowField& flow) {
  CheckFlowField(flow);
  const int w = flow.flow.cols;
  const int h = flow.flow.rows;
  Bytes out;
  out.reserve(12 + 8 * static_cast<size_t>(w) * h);
  AppendF32LE(out, kFloTag);
  AppendU32LE(out, static_cast<uint32_t>(w));
  AppendU32LE(out, static_cast<uint32_t>(h));
  for (int y = 0; y < h; ++y) {
    const cv::Vec2f* row = flow.flow.ptr<cv::Vec2f>(y);
    const uint8_t* valid =
        flow.valid.empty() ? nullptr : flow.valid.ptr<uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      const bool ok = valid == nullptr || valid[x] != 0;
      AppendF32LE(out, ok ? row[x][0] : kFloUnknownValue);
      AppendF32LE(out, ok ? row[x][1] : kFloUnknownValue);
    }
  }
  return out;
}

void WriteFlo(const fs::path& path, const FlowField& flow) {
  WriteFileBytes(path, EncodeFlo(flow));
}

}  // namespace panconvert
