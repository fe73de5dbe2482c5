#pragma once

// Middlebury .flo optical flow (FlyingChairs, AutoFlow, Sintel, Middlebury).
//
// Layout (all little-endian): float32 tag 202021.25 (bytes "PIEH"), int32
// width, int32 height, then width*height (u, v) float32 pairs, row-major.
// A pixel is unknown when |u| > 1e9 or |v| > 1e9 or either is NaN (Middlebury
// flowIO's rule); writers store unknown pixels as 1e10. The file size must be
// exactly 12 + 8*W*H. See docs/formats.md#flo.

#include "core/types.h"
#include "formats/binary_io.h"

#include <filesystem>

namespace panconvert {

inline constexpr float kFloTag = 202021.25f;
inline constexpr float kFloUnknownThreshold = 1e9f;
inline constexpr float kFloUnknownValue = 1e10f;

struct FloHeader {
  int width = 0;
  int height = 0;
};

// Parses and checks the 12-byte header and the file size; no allocation.
FloHeader ReadFloHeader(ByteSpan bytes, const std::filesystem::path& name);

// Unknown pixels become invalid with flow (0, 0); all others are valid.
FlowField ReadFlo(ByteSpan bytes, const std::filesystem::path& name);
FlowField ReadFlo(const std::filesystem::path& path);

// Invalid pixels are written as (1e10, 1e10). Throws std::invalid_argument on
// a malformed FlowField.
Bytes EncodeFlo(const FlowField& flow);
void WriteFlo(const std::filesystem::path& path, const FlowField& flow);

// Throws std::invalid_argument unless flow is CV_32FC2 and valid a matching
// CV_8UC1 (or empty, meaning all valid).
void CheckFlowField(const FlowField& flow);

}  // namespace panconvert
