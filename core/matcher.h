#pragma once

// Reference matchers (issue 10, DESIGN.md §6): one interface, three backends.
// core/ reads no files: an ONNX model comes in as bytes.
//
// Every matcher returns a FlowField on img0's grid in the canonical convention
// (DESIGN.md §2: the point at (x, y) of img0 is at (x + u, y + v) in img1);
// valid = where the backend defines a prediction (e.g. SGBM's invalid
// disparities are invalid, DIS and ONNX are dense).

#include "core/types.h"

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>

namespace panconvert {

class Matcher {
 public:
  virtual ~Matcher() = default;
  // "dis", "sgbm", "onnx".
  virtual std::string_view Name() const = 0;
  // img0, img1: CV_8UC3 BGR (as cv::imdecode gives), same size. Throws
  // std::invalid_argument for empty images, other types or different sizes.
  virtual FlowField Match(const cv::Mat& img0, const cv::Mat& img1) const = 0;
};

// OpenCV DIS optical flow on gray images (cv::DISOpticalFlow).
struct DisMatcherOptions {
  // cv::DISOpticalFlow::PRESET_FAST / MEDIUM / ULTRAFAST = 1 / 2 / 0.
  int preset = 2;
};
std::unique_ptr<Matcher> MakeDisMatcher(const DisMatcherOptions& options = {});

// OpenCV semi-global block matching for rectified stereo. Left reference:
// flow = (-d, 0). For a pair whose img0 is the right view, the matcher runs on
// the horizontally mirrored images and returns (+d, 0): `reference` says which.
enum class StereoSide { kLeftReference, kRightReference };
struct SgbmMatcherOptions {
  int num_disparities = 192;  // multiple of 16
  int block_size = 5;
  StereoSide reference = StereoSide::kLeftReference;
};
std::unique_ptr<Matcher> MakeSgbmMatcher(
    const SgbmMatcherOptions& options = {});

// An ONNX network through OpenCV DNN, with the contract of DESIGN.md §6: two
// inputs image0, image1, float32 (1, 3, H, W), RGB 0-255; each padded by edge
// replication to a multiple of `size_multiple`, padding cropped from output 0
// = flow (1, 2, H, W) in input pixels. tile > 0: overlapping tiles of
// tile x tile with `tile_overlap`, blended with weights falling off toward tile
// edges (PanMatch demo: 448 / 224).
struct OnnxMatcherOptions {
  int size_multiple = 8;
  int tile = 0;
  int tile_overlap = 224;
};
// Throws std::invalid_argument when OpenCV cannot load the model (the message
// says which layer/operator failed where OpenCV reports it).
std::unique_ptr<Matcher> MakeOnnxMatcher(
    std::span<const uint8_t> model_bytes,
    const OnnxMatcherOptions& options = {});

}  // namespace panconvert
