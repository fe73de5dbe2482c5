#pragma once

// Reference matchers (DESIGN.md §6, docs/inference.md): one
// interface, three backends. core/ reads no files: an ONNX model comes in as
// bytes.
//
// Every matcher returns a FlowField on img0's grid in the canonical convention
// (DESIGN.md §2: the point at (x, y) of img0 is at (x + u, y + v) in img1);
// valid = where the backend defines a prediction (SGBM's invalid disparities
// are invalid; DIS and ONNX are dense, minus non-finite outputs).

#include "core/types.h"

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>

namespace panconvert {

// The sample tasks (KEY.json "task") a matcher estimates. Its prediction is
// evaluated only on samples of those tasks; on the others it would be scored
// for something it does not try to do (SGBM searches along the rows only, so
// on a flow pair its "flow" is a disparity and its EPE meaningless).
struct MatcherTasks {
  bool flow = true;
  bool stereo = true;
  bool posed = true;
  // "flow", "stereo" or "posed"; any other task name is treated as "flow" (a
  // bare image pair with a flow between them).
  bool Estimates(std::string_view task) const;
  // "flow, stereo, posed" (the estimated ones, in that order).
  std::string ToString() const;
  bool operator==(const MatcherTasks&) const = default;
};

// "flow,stereo" (comma-separated, any order, at least one) -> MatcherTasks.
// Throws std::invalid_argument naming an unknown or missing task.
MatcherTasks ParseMatcherTasks(std::string_view list);

// What each matcher estimates, in one table (docs/inference.md "Which tasks
// a matcher is evaluated on"):
//
//   matcher  flow  stereo  posed  why
//   dis      yes   yes     yes    dense 2-D flow between any two images
//   sgbm     -     yes     -      a disparity along the rows of a rectified
//                                 pair: flow (-d, 0) / (+d, 0), never v
//   onnx     yes   yes     yes    the model contract's default (DESIGN.md
//                                 §6); OnnxMatcherOptions::tasks narrows it
struct MatcherTaskRow {
  std::string_view matcher;
  MatcherTasks tasks;
  std::string_view why;
};
std::span<const MatcherTaskRow> MatcherTaskTable();

class Matcher {
 public:
  virtual ~Matcher() = default;
  // "dis", "sgbm", "onnx".
  virtual std::string_view Name() const = 0;
  // The tasks this matcher estimates: its row of MatcherTaskTable(), or
  // every task for a name the table does not hold (test matchers).
  virtual MatcherTasks Tasks() const;
  // img0, img1: CV_8UC3 BGR (as cv::imdecode gives), same size. Throws
  // std::invalid_argument for empty images, other types or different sizes.
  virtual FlowField Match(const cv::Mat& img0, const cv::Mat& img1) const = 0;
};

// OpenCV DIS optical flow (cv::DISOpticalFlow) on the gray images
// (cv::COLOR_BGR2GRAY). Dense: every pixel with a finite flow is valid.
struct DisMatcherOptions {
  // cv::DISOpticalFlow::PRESET_ULTRAFAST / FAST / MEDIUM = 0 / 1 / 2.
  int preset = 2;
};
// Throws std::invalid_argument for an unknown preset.
std::unique_ptr<Matcher> MakeDisMatcher(const DisMatcherOptions& options = {});

// OpenCV semi-global block matching (cv::StereoSGBM, MODE_SGBM_3WAY, P1 =
// 8 * 3 * block^2, P2 = 32 * 3 * block^2 as in OpenCV's stereo_match sample)
// for rectified stereo. Left reference (img0 = left, img1 = right): flow =
// (-d, 0). Right reference (img0 = right, img1 = left): the matcher runs on
// the horizontally mirrored images, where the right view plays the left one,
// mirrors the disparity back and returns (+d, 0). Invalid where SGBM reports
// no disparity (uniqueness/speckle filters, the first num_disparities columns
// of the reference view).
enum class StereoSide { kLeftReference, kRightReference };
struct SgbmMatcherOptions {
  int num_disparities = 192;  // > 0, multiple of 16
  int block_size = 5;         // odd, >= 1
  StereoSide reference = StereoSide::kLeftReference;
};
// Throws std::invalid_argument for options SGBM rejects.
std::unique_ptr<Matcher> MakeSgbmMatcher(
    const SgbmMatcherOptions& options = {});

// An ONNX network through OpenCV DNN, with the contract of DESIGN.md §6:
//  - inputs `input0_name`, `input1_name` (image0, image1), each float32
//    (1, 3, H, W), RGB, values 0-255;
//  - each image is padded by edge replication to a multiple of
//    `size_multiple`, the padding split as RAFT's InputPadder does
//    (floor(pad / 2) left / top, the rest right / bottom), and the padding is
//    cropped from the output;
//  - output `output_name` (empty = the network's first unconnected output) is
//    the flow (1, 2, H, W) in input pixels;
//  - tile > 0: the padded image is covered by tile x tile windows (or the
//    whole extent along a side shorter than the tile) whose starts step by
//    tile - tile_overlap from 0, the last one flush with the far edge (as
//    PanMatch's src/Models/tile.py), and the tile predictions are blended
//    with the Gaussian weights exp(-r^2 / (2 sigma^2)), r = distance to the
//    tile centre in tile-normalised units (PanMatch demo: sigma 0.05).
//    Blending is in double precision: a network whose output at a pixel does
//    not depend on the window gives exactly its untiled output.
//  - scale != 1: both images are first resized by `scale` (cv::resize,
//    INTER_AREA when shrinking, INTER_LINEAR when enlarging; W' =
//    round(scale W)), the steps above run at that size, and the flow is
//    resized back bilinearly with u multiplied by W / W' and v by H / H'
//    (cv::resize maps pixel centres affinely, so displacements scale so);
//    a pixel is valid when all the low-resolution pixels it reads are.
// Valid where both flow components are finite.
struct OnnxMatcherOptions {
  int size_multiple = 8;     // >= 1
  int tile = 0;              // 0 = no tiling, else a multiple of size_multiple
  int tile_overlap = 224;    // 0 <= overlap < tile
  double tile_sigma = 0.05;  // > 0
  double scale = 1.0;        // in (0, 8]
  std::string input0_name = "image0";
  std::string input1_name = "image1";
  std::string output_name;
  // The tasks the model was made for (default: all, MatcherTaskTable()).
  MatcherTasks tasks;
};
// Throws std::invalid_argument when the options are inconsistent or OpenCV
// cannot load the model (the message carries OpenCV's, which names the node
// and operator, e.g. "Can't create layer ... of type GridSample").
std::unique_ptr<Matcher> MakeOnnxMatcher(
    std::span<const uint8_t> model_bytes,
    const OnnxMatcherOptions& options = {});

}  // namespace panconvert
