#pragma once

// 16-bit PNG ground-truth encodings that share one decoder: KITTI flow and
// disparity, generic scaled uint16 maps (CREStereo disparity, Virtual KITTI 2
// depth, FallingThings depth), Virtual KITTI 2 flow, Dynamic Replica
// float16-bits PNGs and Kubric flow. Every reader goes through
// DecodeImage() (container and truncation checks) and then checks the
// channel count and bit depth it needs.
//
// OpenCV returns 16-bit colour PNGs in BGR order: PNG R is channel 2, G is
// channel 1, B is channel 0. See docs/formats.md#16-bit-png-encodings.

#include "core/types.h"
#include "formats/binary_io.h"
#include "formats/scalar_field.h"

#include <filesystem>
#include <string>
#include <vector>

namespace panconvert {

// Decodes a PNG and requires CV_16U with `channels` channels.
cv::Mat DecodePng16(ByteSpan bytes,
                    const std::filesystem::path& name,
                    int channels,
                    const std::string& what);

// ---- KITTI 2012/2015 (also HD1K) flow: R = 64 u + 2^15, G = 64 v + 2^15,
// B = valid (1) / invalid (0). Valid where B != 0.
FlowField ReadKittiFlowPng(ByteSpan bytes, const std::filesystem::path& name);
FlowField ReadKittiFlowPng(const std::filesystem::path& path);
// Writes round(64 u + 32768); components beyond +-511 px (not representable)
// and invalid pixels are written as R = G = 32768, B = 0 (as KITTI's files).
Bytes EncodeKittiFlowPng(const FlowField& flow);
void WriteKittiFlowPng(const std::filesystem::path& path,
                       const FlowField& flow);

// ---- Scaled single-channel uint16: value = raw * scale; raw codes listed in
// invalid_raw mark invalid pixels.
struct Uint16Encoding {
  double scale = 1.0;
  std::vector<uint16_t> invalid_raw;
  const char* unit = "";
};

inline const Uint16Encoding kKittiDisparityEncoding{1.0 / 256.0, {0}, "px"};
inline const Uint16Encoding kCreStereoDisparityEncoding{1.0 / 32.0, {0}, "px"};
// Centimetres; 65535 (655.35 m) = sky / far clip, treated as invalid.
inline const Uint16Encoding kVkitti2DepthEncoding{0.01, {65535}, "m"};
// 1e-4 m per unit (RAFT-Stereo's d = fx * 6 cm * 100 / raw); 0 = no depth.
inline const Uint16Encoding kFallingThingsDepthEncoding{1e-4, {0}, "m"};

ScalarField ReadScaledPng(ByteSpan bytes,
                          const std::filesystem::path& name,
                          const Uint16Encoding& encoding);
ScalarField ReadScaledPng(const std::filesystem::path& path,
                          const Uint16Encoding& encoding);
// raw = round(value / scale) for valid pixels, invalid_raw[0] elsewhere.
// Throws std::invalid_argument when a valid value falls outside 0..65535 or
// onto an invalid code.
Bytes EncodeScaledPng(const ScalarField& field, const Uint16Encoding& encoding);

inline ScalarField ReadKittiDisparityPng(const std::filesystem::path& path) {
  return ReadScaledPng(path, kKittiDisparityEncoding);
}

// ---- Virtual KITTI 2 flow: u = (2 R / 65535 - 1) (W - 1),
// v = (2 G / 65535 - 1) (H - 1); B = 0 marks invalid.
FlowField ReadVkitti2FlowPng(ByteSpan bytes, const std::filesystem::path& name);
FlowField ReadVkitti2FlowPng(const std::filesystem::path& path);
// Writes B = 65535 for valid pixels, (0, 0, 0) for invalid ones.
Bytes EncodeVkitti2FlowPng(const FlowField& flow);

// ---- Dynamic Replica: single-channel uint16 PNG whose samples are IEEE
// float16 bit patterns. Depth is H x W; flow is one H x 2W image (left half
// u, right half v). Flow validity comes from a separate mask PNG; here a pixel
// is valid where u and v are finite.
cv::Mat ReadDynamicReplicaDepthPng(ByteSpan bytes,
                                   const std::filesystem::path& name);
cv::Mat ReadDynamicReplicaDepthPng(const std::filesystem::path& path);
FlowField ReadDynamicReplicaFlowPng(ByteSpan bytes,
                                    const std::filesystem::path& name);
FlowField ReadDynamicReplicaFlowPng(const std::filesystem::path& path);
Bytes EncodeDynamicReplicaDepthPng(const cv::Mat& depth);  // CV_32FC1
Bytes EncodeDynamicReplicaFlowPng(const cv::Mat& flow);    // CV_32FC2

// ---- MPI Sintel stereo disparity: 8-bit RGB PNG, d = 4 R + G / 2^6 + B / 2^14
// (pixels). Every pixel is valid here; occlusion / out-of-frame masks are
// separate files applied by the converter.
ScalarField ReadSintelDisparityPng(ByteSpan bytes,
                                   const std::filesystem::path& name);
ScalarField ReadSintelDisparityPng(const std::filesystem::path& path);
// Throws std::invalid_argument for values outside [0, 1024).
Bytes EncodeSintelDisparityPng(const cv::Mat& disparity);  // CV_32FC1

// ---- Kubric flow PNG: stored = (flow - min) * 65535 / (max - min) per video
// and direction (data_ranges.json), R = delta row, G = delta column, B = 0.
// Returns (u, v) = (delta column, delta row) in the stored unit; all pixels
// valid. Unit detection (normalised vs pixels) is the converter's job.
struct KubricRange {
  double min = 0.0;
  double max = 0.0;
};
FlowField ReadKubricFlowPng(ByteSpan bytes,
                            const std::filesystem::path& name,
                            const KubricRange& range);
FlowField ReadKubricFlowPng(const std::filesystem::path& path,
                            const KubricRange& range);
Bytes EncodeKubricFlowPng(const cv::Mat& flow, const KubricRange& range);

}  // namespace panconvert
