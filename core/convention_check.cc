#include "core/convention_check.h"

#include "core/warp.h"

#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

namespace panconvert {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// Keeps ratios finite for exact synthetic pairs (GT error 0).
constexpr double kErrorFloor = 1e-6;

// |a - b| per pixel of two CV_32FC2 fields.
cv::Mat DifferenceMagnitude(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat out(a.size(), CV_32FC1);
  for (int y = 0; y < a.rows; ++y) {
    const cv::Vec2f* pa = a.ptr<cv::Vec2f>(y);
    const cv::Vec2f* pb = b.ptr<cv::Vec2f>(y);
    float* o = out.ptr<float>(y);
    for (int x = 0; x < a.cols; ++x) {
      const cv::Vec2f d = pa[x] - pb[x];
      o[x] = std::sqrt(d[0] * d[0] + d[1] * d[1]);
    }
  }
  return out;
}

double MarginOf(Alternative alternative, const ConventionCheckOptions& o) {
  switch (alternative) {
    case Alternative::kHalfPixelPlus:
    case Alternative::kHalfPixelMinus:
      return o.half_pixel_margin;
    case Alternative::kMaskInverted:
      return o.mask_margin;
    default:
      return o.margin;
  }
}

// Ratio and verdict from the two errors on the same pixels.
void SetRatio(AlternativeResult* r) {
  r->ratio = r->pixels > 0 ? (r->alternative_error + kErrorFloor) /
                                 (r->gt_error + kErrorFloor)
                           : kNaN;
}

void Decide(const ConventionCheckOptions& options, AlternativeResult* r) {
  r->tested = true;
  SetRatio(r);
  const double margin = MarginOf(r->alternative, options);
  if (r->ratio >= margin) {
    r->verdict = Verdict::kPass;
  } else if (r->ratio < 1.0 / margin) {
    r->verdict = Verdict::kFail;
  } else {
    r->verdict = Verdict::kUndecided;
    r->reason = "ratio between 1/margin and margin";
  }
}

// Flow copied from the nearest valid pixel into invalid pixels within `band`
// px of one; `band_mask` receives those pixels.
cv::Mat FillFromNearestValid(const cv::Mat& flow,
                             const cv::Mat& valid,
                             int band,
                             cv::Mat* band_mask) {
  cv::Mat invalid = valid == 0;
  cv::Mat distance, labels;
  cv::distanceTransform(invalid,
                        distance,
                        labels,
                        cv::DIST_L2,
                        cv::DIST_MASK_5,
                        cv::DIST_LABEL_PIXEL);
  // Label -> position of its (valid) source pixel.
  std::vector<cv::Point> source(static_cast<size_t>(flow.total()) + 1,
                                cv::Point(-1, -1));
  for (int y = 0; y < flow.rows; ++y) {
    const uint8_t* v = valid.ptr<uint8_t>(y);
    const int* l = labels.ptr<int>(y);
    for (int x = 0; x < flow.cols; ++x) {
      if (v[x] != 0 && l[x] >= 0 && static_cast<size_t>(l[x]) < source.size())
        source[static_cast<size_t>(l[x])] = cv::Point(x, y);
    }
  }
  cv::Mat filled(flow.size(), CV_32FC2, cv::Scalar(0.0f, 0.0f));
  *band_mask = cv::Mat(flow.size(), CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < flow.rows; ++y) {
    const uint8_t* v = valid.ptr<uint8_t>(y);
    const float* d = distance.ptr<float>(y);
    const int* l = labels.ptr<int>(y);
    cv::Vec2f* out = filled.ptr<cv::Vec2f>(y);
    uint8_t* b = band_mask->ptr<uint8_t>(y);
    for (int x = 0; x < flow.cols; ++x) {
      if (v[x] != 0 || d[x] > static_cast<float>(band)) continue;
      if (l[x] < 0 || static_cast<size_t>(l[x]) >= source.size()) continue;
      const cv::Point s = source[static_cast<size_t>(l[x])];
      if (s.x < 0) continue;
      out[x] = flow.at<cv::Vec2f>(s);
      b[x] = 255;
    }
  }
  return filled;
}

}  // namespace

bool IsFineTest(Alternative alternative) {
  return alternative == Alternative::kHalfPixelPlus ||
         alternative == Alternative::kHalfPixelMinus ||
         alternative == Alternative::kMaskInverted;
}

std::string_view AlternativeId(Alternative alternative) {
  switch (alternative) {
    case Alternative::kZeroFlow:
      return "zero_flow";
    case Alternative::kUSignFlipped:
      return "u_flip";
    case Alternative::kVSignFlipped:
      return "v_flip";
    case Alternative::kUvSwapped:
      return "uv_swap";
    case Alternative::kReversed:
      return "reversed";
    case Alternative::kNegated:
      return "negated";
    case Alternative::kHalfPixelPlus:
      return "half_pixel_plus";
    case Alternative::kHalfPixelMinus:
      return "half_pixel_minus";
    case Alternative::kScaleTimesTwo:
      return "scale_x2";
    case Alternative::kScaleHalf:
      return "scale_half";
    case Alternative::kMaskInverted:
      return "mask_inverted";
  }
  return "unknown";
}

std::string_view AlternativeName(Alternative alternative) {
  switch (alternative) {
    case Alternative::kZeroFlow:
      return "zero flow";
    case Alternative::kUSignFlipped:
      return "u sign flipped";
    case Alternative::kVSignFlipped:
      return "v sign flipped";
    case Alternative::kUvSwapped:
      return "u and v swapped";
    case Alternative::kReversed:
      return "flow from img1 to img0 (reversed)";
    case Alternative::kNegated:
      return "flow from img1 to img0, negated (-u, -v)";
    case Alternative::kHalfPixelPlus:
      return "half-pixel shift +0.5";
    case Alternative::kHalfPixelMinus:
      return "half-pixel shift -0.5";
    case Alternative::kScaleTimesTwo:
      return "scale x2";
    case Alternative::kScaleHalf:
      return "scale /2";
    case Alternative::kMaskInverted:
      return "valid mask inverted";
  }
  return "unknown";
}

std::string_view VerdictName(Verdict verdict) {
  switch (verdict) {
    case Verdict::kPass:
      return "pass";
    case Verdict::kFail:
      return "fail";
    case Verdict::kUndecided:
      return "undecided";
  }
  return "unknown";
}

cv::Mat AlternativeFlow(const cv::Mat& flow, Alternative alternative) {
  if (flow.type() != CV_32FC2) {
    throw std::invalid_argument("AlternativeFlow: flow must be CV_32FC2");
  }
  cv::Mat out(flow.size(), CV_32FC2);
  for (int y = 0; y < flow.rows; ++y) {
    const cv::Vec2f* in = flow.ptr<cv::Vec2f>(y);
    cv::Vec2f* o = out.ptr<cv::Vec2f>(y);
    for (int x = 0; x < flow.cols; ++x) {
      const float u = in[x][0];
      const float v = in[x][1];
      switch (alternative) {
        case Alternative::kZeroFlow:
          o[x] = {0.0f, 0.0f};
          break;
        case Alternative::kUSignFlipped:
          o[x] = {-u, v};
          break;
        case Alternative::kVSignFlipped:
          o[x] = {u, -v};
          break;
        case Alternative::kUvSwapped:
          o[x] = {v, u};
          break;
        case Alternative::kNegated:
          o[x] = {-u, -v};
          break;
        case Alternative::kHalfPixelPlus:
          o[x] = {u + 0.5f, v + 0.5f};
          break;
        case Alternative::kHalfPixelMinus:
          o[x] = {u - 0.5f, v - 0.5f};
          break;
        case Alternative::kScaleTimesTwo:
          o[x] = {2.0f * u, 2.0f * v};
          break;
        case Alternative::kScaleHalf:
          o[x] = {0.5f * u, 0.5f * v};
          break;
        case Alternative::kReversed:
        case Alternative::kMaskInverted:
          throw std::invalid_argument(
              "AlternativeFlow: not a flow-type alternative");
      }
    }
  }
  return out;
}

std::string CheckConventionOptions(const ConventionCheckOptions& o) {
  if (o.census.radius < 1 || o.census.radius > 5) return "census radius 1..5";
  if (!(o.census.soft_threshold > 0.0)) return "census soft_threshold > 0";
  if (!(o.margin > 1.0)) return "margin must be > 1";
  if (!(o.half_pixel_margin > 1.0)) return "half_pixel_margin must be > 1";
  if (!(o.mask_margin > 1.0)) return "mask_margin must be > 1";
  if (!(o.min_flow_px >= 0.0)) return "min_flow_px must be >= 0";
  if (!(o.min_difference_px >= 0.0)) return "min_difference_px must be >= 0";
  if (o.min_pixels < 1) return "min_pixels must be >= 1";
  if (o.min_mask_pixels < 1) return "min_mask_pixels must be >= 1";
  if (o.mask_band_px < 1) return "mask_band_px must be >= 1";
  return "";
}

namespace {

// Rejects what the check cannot measure before any work is done.
void ValidateCheckInputs(const cv::Mat& image0,
                         const FlowField& flow,
                         const ConventionCheckOptions& options) {
  if (const std::string problem = CheckConventionOptions(options);
      !problem.empty()) {
    throw std::invalid_argument("CheckConventions: " + problem);
  }
  if (flow.flow.type() != CV_32FC2 || flow.valid.type() != CV_8UC1 ||
      flow.valid.size() != flow.flow.size()) {
    throw std::invalid_argument(
        "CheckConventions: flow must be CV_32FC2 with a CV_8UC1 mask");
  }
  if (image0.size() != flow.flow.size()) {
    throw std::invalid_argument(
        "CheckConventions: image0 and flow differ in size");
  }
}

// What every alternative is measured against: the photometric images, img0's
// census signature and the GT's per-pixel error, computed once per pair.
struct GtMeasurement {
  cv::Mat gray0;
  cv::Mat gray1;
  CensusSignature signature0;
  cv::Mat valid;      // GT mask as 0/255
  cv::Mat magnitude;  // |F| per pixel
  cv::Mat tested;     // valid and in view under the GT
};

// Census distance of img0 to img1 warped back by `field` (NaN out of view).
cv::Mat CensusErrorOf(const GtMeasurement& gt,
                      const cv::Mat& field,
                      cv::Mat* warped) {
  WarpResult warp = BackwardWarp(gt.gray1, field);
  cv::Mat error = CensusDistance(gt.signature0, warp.image, warp.in_view);
  if (warped != nullptr) *warped = warp.image;
  return error;
}

// Fraction of the invalid pixels within 10 px of a valid one that lie within
// mask_band_px of it. Sparse GT (KITTI's lidar): the invalid pixels are gaps
// among valid ones, not occluded regions, so the nearest valid flow fits them
// and the test says nothing about the mask. Where invalid pixels form
// regions, the band is a thin edge of them: about 3 in 10 lie in the band;
// among gaps almost all do.
double InterleavedFraction(const cv::Mat& valid, int mask_band_px) {
  cv::Mat distance;
  cv::distanceTransform(valid == 0, distance, cv::DIST_L2, 3);
  const int64_t near = cv::countNonZero((distance > 0) & (distance <= 10));
  const int64_t in_band =
      cv::countNonZero((distance > 0) & (distance <= mask_band_px));
  return near > 0 ? static_cast<double>(in_band) / static_cast<double>(near)
                  : 0.0;
}

// The mask-inverted test: fill the invalid band next to valid pixels with
// the nearest valid flow and see whether it explains the images as well as
// the GT does where it is valid.
AlternativeResult TestMaskInverted(const GtMeasurement& gt,
                                   const FlowField& flow,
                                   const ConventionCheck& check,
                                   const ConventionCheckOptions& options) {
  AlternativeResult r;
  r.alternative = Alternative::kMaskInverted;
  r.ratio = kNaN;
  if (check.valid_pixels == static_cast<int64_t>(gt.valid.total()) ||
      check.valid_pixels == 0) {
    r.reason =
        check.valid_pixels == 0 ? "no valid pixels" : "no invalid pixels";
    return r;
  }
  cv::Mat band;
  const cv::Mat filled =
      FillFromNearestValid(flow.flow, gt.valid, options.mask_band_px, &band);
  const cv::Mat alternative_error = CensusErrorOf(gt, filled, nullptr);
  r.alternative_error = MaskedMean(alternative_error, band, &r.pixels);
  r.gt_error = check.gt_error;
  r.difference_px = kNaN;
  SetRatio(&r);
  const double interleaved =
      InterleavedFraction(gt.valid, options.mask_band_px);
  if (r.pixels < options.min_mask_pixels ||
      check.tested_pixels < options.min_mask_pixels) {
    r.reason = "too few invalid pixels near valid ones";
  } else if (interleaved > options.mask_sparse_fraction) {
    char reason[128];
    std::snprintf(reason,
                  sizeof(reason),
                  "sparse mask: invalid pixels lie among valid ones "
                  "(%.0f %% of those within 10 px are within %d px)",
                  100.0 * interleaved,
                  options.mask_band_px);
    r.reason = reason;
  } else {
    Decide(options, &r);
  }
  return r;
}

// A flow-convention alternative: the same F read another way, compared with
// the GT on the pixels both keep in view.
AlternativeResult TestFlowAlternative(Alternative alternative,
                                      const GtMeasurement& gt,
                                      const cv::Mat& image0,
                                      const cv::Mat& image1,
                                      const FlowField& flow,
                                      const ConventionCheck& check,
                                      const ConventionCheckOptions& options) {
  AlternativeResult r;
  r.alternative = alternative;
  r.ratio = kNaN;
  cv::Mat common;
  cv::Mat alternative_error;
  if (alternative == Alternative::kReversed) {
    if (image1.size() != image0.size()) {
      r.reason = "img0 and img1 differ in size";
      return r;
    }
    // F read as a flow on img1's grid: img0 sampled at q + F(q) against
    // img1's signature at q.
    const CensusSignature signature1 =
        ComputeCensus(gt.gray1, cv::Mat(), options.census);
    WarpResult warp = BackwardWarp(gt.gray0, flow.flow);
    alternative_error = CensusDistance(signature1, warp.image, warp.in_view);
    common = FiniteMask(alternative_error, gt.tested);
    r.difference_px = 2.0 * MaskedMedian(gt.magnitude, common);
  } else {
    const cv::Mat field = AlternativeFlow(flow.flow, alternative);
    alternative_error = CensusErrorOf(gt, field, nullptr);
    common = FiniteMask(alternative_error, gt.tested);
    r.difference_px =
        MaskedMedian(DifferenceMagnitude(field, flow.flow), common);
  }
  r.alternative_error = MaskedMean(alternative_error, common, &r.pixels);
  r.gt_error = MaskedMean(check.error_map, common, nullptr);
  SetRatio(&r);
  const bool half_pixel = alternative == Alternative::kHalfPixelPlus ||
                          alternative == Alternative::kHalfPixelMinus;
  if (r.pixels < options.min_pixels) {
    r.reason = "too few pixels in view under both";
  } else if (!half_pixel && !(r.difference_px >= options.min_difference_px)) {
    r.reason = "moves the flow by less than min_difference_px";
  } else {
    Decide(options, &r);
  }
  return r;
}

// The pair passes only when the GT clearly beats every coarse alternative
// that could be decided (fine tests may stay undecided), given that it
// passed its own test. Sets `reason` when it passes.
bool ClearlyPasses(const ConventionCheck& check, std::string* reason) {
  if (check.alternatives.front().verdict != Verdict::kPass) return false;
  int fine_undecided = 0;
  for (const AlternativeResult& r : check.alternatives) {
    if (!r.tested || r.verdict != Verdict::kUndecided) continue;
    if (!IsFineTest(r.alternative)) return false;
    ++fine_undecided;
  }
  *reason = fine_undecided == 0
                ? "GT clearly beats every decidable alternative"
                : "GT clearly beats every coarse alternative; " +
                      std::to_string(fine_undecided) +
                      " fine test(s) undecided";
  return true;
}

// Sets the pair's verdict from the alternatives: any clear failure wins
// (the most convincing one is named), then the reasons a pass is withheld.
void DecideOverall(const ConventionCheckOptions& options,
                   ConventionCheck* check) {
  if (check->tested_pixels < options.min_pixels) {
    check->verdict = Verdict::kUndecided;
    check->reason = "too few valid pixels in view (" +
                    std::to_string(check->tested_pixels) + ")";
    return;
  }
  const AlternativeResult* worst = nullptr;
  for (const AlternativeResult& r : check->alternatives) {
    if (r.verdict == Verdict::kFail &&
        (worst == nullptr || r.ratio < worst->ratio))
      worst = &r;
  }
  if (worst != nullptr) {
    check->verdict = Verdict::kFail;
    check->most_likely = worst->alternative;
    char ratio[32];
    std::snprintf(ratio, sizeof(ratio), "%.3f", worst->ratio);
    check->reason = std::string(AlternativeName(worst->alternative)) +
                    " clearly explains the images better (ratio " + ratio + ")";
    return;
  }
  if (!(check->median_flow_px >= options.min_flow_px)) {
    check->verdict = Verdict::kUndecided;
    check->reason = "median |flow| below min_flow_px: too small to pass";
    return;
  }
  std::string pass_reason;
  if (ClearlyPasses(*check, &pass_reason)) {
    check->verdict = Verdict::kPass;
    check->reason = pass_reason;
    return;
  }
  check->verdict = Verdict::kUndecided;
  check->reason = "some alternative is not clearly beaten";
}

}  // namespace

ConventionCheck CheckConventions(const cv::Mat& image0,
                                 const cv::Mat& image1,
                                 const FlowField& flow,
                                 const ConventionCheckOptions& options) {
  ValidateCheckInputs(image0, flow, options);
  GtMeasurement gt;
  gt.gray0 = PhotometricGray(image0);
  gt.gray1 = PhotometricGray(image1);
  gt.signature0 = ComputeCensus(gt.gray0, cv::Mat(), options.census);

  ConventionCheck check;
  gt.valid = flow.valid != 0;
  check.valid_pixels = cv::countNonZero(gt.valid);
  gt.magnitude = DifferenceMagnitude(
      flow.flow, cv::Mat::zeros(flow.flow.size(), CV_32FC2));
  check.median_flow_px =
      check.valid_pixels > 0 ? MaskedMedian(gt.magnitude, gt.valid) : 0.0;
  check.error_map = CensusErrorOf(gt, flow.flow, &check.warped_gray);
  gt.tested = FiniteMask(check.error_map, gt.valid);
  check.gt_error = MaskedMean(check.error_map, gt.tested, &check.tested_pixels);
  // Untested pixels are NaN in the map the pictures show.
  check.error_map.setTo(std::numeric_limits<float>::quiet_NaN(),
                        gt.tested == 0);

  for (const Alternative alternative : kAllAlternatives) {
    check.alternatives.push_back(
        alternative == Alternative::kMaskInverted
            ? TestMaskInverted(gt, flow, check, options)
            : TestFlowAlternative(
                  alternative, gt, image0, image1, flow, check, options));
  }
  DecideOverall(options, &check);
  return check;
}

}  // namespace panconvert
