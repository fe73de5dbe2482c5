#pragma once

// The convention doctor's per-sample test (docs/validation.md): is a stored
// ground-truth flow field the right one for its image pair, or does one of
// the plausible conversion mistakes explain the images better?
//
// The GT flow F (img0 -> img1) is checked by warping: img1 is sampled at
// p + F(p) (core/warp.h, bilinear) and compared with img0 by the soft census
// distance (core/photometric.h) on valid pixels whose census windows are
// wholly in view. Each alternative A gives a second error on the SAME pixels
// (valid, and in view under both F and A), and the ratio
//   ratio(A) = mean error under A / mean error under F
// says how much better F explains the images. Alternatives:
//   zero flow          (0, 0)                 the do-nothing baseline
//   u sign flipped     (-u, v)                e.g. d = +u for a left reference
//   v sign flipped     (u, -v)                y-up instead of y-down
//   u and v swapped    (v, u)                 (row, col) order
//   reversed           F read as img1 -> img0: img0 sampled at q + F(q)
//                      compared with img1     a wrong-direction conversion
//                                             (the img1 -> img0 field on
//                                             img1's grid)
//   negated            (-u, -v)               the same error where the
//                                             reverse field was negated
//                                             onto img0's grid (-F is the
//                                             reverse flow up to the change
//                                             of grid)
//   half pixel +/-     F + (0.5, 0.5), F - (0.5, 0.5)   corner vs centre origin
//   scale x2, scale /2 2 F, F / 2             disparity / resolution factor
//   mask inverted      F's invalid pixels (within mask_band_px of a valid
//                      pixel, flow from the nearest valid pixel) against the
//                      valid ones: ratio = error on that band / error on the
//                      valid pixels. Invalid pixels of a right mask are
//                      occluded or unmeasured, so they match worse.
//
// Decision (margins m in ConventionCheckOptions): an alternative is "pass"
// (clearly beaten by F) when ratio >= m, "fail" when ratio < 1 / m (it
// clearly explains the images better than F), else "undecided"; it is
// undecided without a ratio test when it moves the flow by less than
// min_difference_px (median over the pixel set; the half-pixel shift always
// moves by 0.71 px and is exempt) or leaves fewer than min_pixels pixels.
// The sample is undecided when fewer than min_pixels pixels can be tested;
// otherwise it fails when any alternative fails (the most likely convention
// error is the failing alternative with the lowest ratio); it is undecided
// when the median |F| over valid pixels is below min_flow_px (too small to
// vouch for); it passes when none fails and
// every tested coarse alternative (all but the fine tests: half-pixel shifts
// and mask inverted) is clearly beaten, zero flow included; else undecided.
// The fine tests can fail a sample but not hold back its pass: how sharply
// a 0.7 px shift shows depends on image quality (KITTI's lidar GT sits
// 0.25 px from the photometric optimum), and invalid pixels may be merely
// unmeasured rather than occluded (KITTI's lidar gaps).

#include "core/photometric.h"
#include "core/types.h"

#include <opencv2/core.hpp>

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace panconvert {

enum class Alternative {
  kZeroFlow,
  kUSignFlipped,
  kVSignFlipped,
  kUvSwapped,
  kReversed,
  kNegated,
  kHalfPixelPlus,
  kHalfPixelMinus,
  kScaleTimesTwo,
  kScaleHalf,
  kMaskInverted,
};

inline constexpr std::array<Alternative, 11> kAllAlternatives = {
    Alternative::kZeroFlow,
    Alternative::kUSignFlipped,
    Alternative::kVSignFlipped,
    Alternative::kUvSwapped,
    Alternative::kReversed,
    Alternative::kNegated,
    Alternative::kHalfPixelPlus,
    Alternative::kHalfPixelMinus,
    Alternative::kScaleTimesTwo,
    Alternative::kScaleHalf,
    Alternative::kMaskInverted,
};

// Short identifier for JSON: "zero_flow", "u_flip", "v_flip", "uv_swap",
// "reversed", "negated", "half_pixel_plus", "half_pixel_minus", "scale_x2",
// "scale_half", "mask_inverted".
std::string_view AlternativeId(Alternative alternative);
// True for the fine tests (half-pixel shifts, mask inverted), see above.
bool IsFineTest(Alternative alternative);
// Human-readable name: "zero flow", "u sign flipped", "v sign flipped",
// "u and v swapped", "flow from img1 to img0 (reversed)", "flow from img1
// to img0, negated onto img0's grid (-u, -v)", "half-pixel shift
// +0.5", "half-pixel shift -0.5", "scale x2", "scale /2", "valid mask
// inverted".
std::string_view AlternativeName(Alternative alternative);
// The flow field of a flow-type alternative (not kReversed, kMaskInverted),
// CV_32FC2 like `flow`.
cv::Mat AlternativeFlow(const cv::Mat& flow, Alternative alternative);

enum class Verdict { kPass, kFail, kUndecided };
// "pass" / "fail" / "undecided".
std::string_view VerdictName(Verdict verdict);

struct ConventionCheckOptions {
  CensusOptions census;
  // Clear-win margins on ratio = alternative error / GT error.
  double margin = 1.25;             // zero flow, sign, swap, reversed, scale
  double half_pixel_margin = 1.05;  // +-(0.5, 0.5)
  double mask_margin = 1.15;        // mask inverted (also fails < 1/margin)
  double min_flow_px = 1.0;         // median |F| below this: undecided
  double min_difference_px = 0.5;   // alternative moves less: undecided
  int64_t min_pixels = 1000;        // fewer test pixels: undecided
  int64_t min_mask_pixels = 300;    // fewer invalid band pixels: undecided
  int mask_band_px = 3;             // invalid band tested by mask inverted
  // Mask inverted is undecided for sparse GT (lidar): when more than this
  // fraction of the invalid pixels within 10 px of a valid pixel lie within
  // mask_band_px of one (invalid regions give about mask_band_px / 10).
  double mask_sparse_fraction = 0.8;
};

// Empty when valid, else the first problem.
std::string CheckConventionOptions(const ConventionCheckOptions& options);

struct AlternativeResult {
  Alternative alternative = Alternative::kZeroFlow;
  Verdict verdict = Verdict::kUndecided;
  bool tested = false;    // the ratio test ran (else reason says why)
  double ratio = 0.0;     // NaN when not measured
  double gt_error = 0.0;  // GT mean error on the common pixels
  double alternative_error = 0.0;
  int64_t pixels = 0;          // common pixels
  double difference_px = 0.0;  // median |A - F| over them
  std::string reason;          // why undecided, when it is
};

struct ConventionCheck {
  Verdict verdict = Verdict::kUndecided;
  std::string reason;         // one line
  double gt_error = 0.0;      // mean census distance, valid in-view pixels
  int64_t tested_pixels = 0;  // those pixels
  int64_t valid_pixels = 0;
  double median_flow_px = 0.0;                  // median |F| over valid pixels
  std::vector<AlternativeResult> alternatives;  // kAllAlternatives order
  // The failing alternative with the lowest ratio (set when verdict = fail).
  std::optional<Alternative> most_likely;
  // For pictures: img1 warped into img0 (CV_32FC1 gray, 0 out of view) and
  // the GT's per-pixel census distance (CV_32FC1, NaN where untested).
  cv::Mat warped_gray;
  cv::Mat error_map;
};

// Checks `flow` (FlowField of image0's size) against the pair. Images:
// CV_8UC1/3/4 or CV_32FC1/3/4 (BGR); image1 may differ in size (then
// kReversed is undecided). Throws std::invalid_argument on bad types/sizes.
ConventionCheck CheckConventions(const cv::Mat& image0,
                                 const cv::Mat& image1,
                                 const FlowField& flow,
                                 const ConventionCheckOptions& options = {});

}  // namespace panconvert
