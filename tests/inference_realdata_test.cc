// Reference matchers on the real samples (../shared/realdata, SOURCES.md):
// KITTI 2015 stereo 000046 and flow 000000, Middlebury 2014 Motorcycle
// (trainingQ). Metrics must fall in the plausible ranges documented in
// docs/inference.md (measured values there); a convention error (sign of the
// disparity, swapped images, BGR/RGB) would put them far outside. Skips with
// a message when the folder is absent.

#include "core/disparity.h"
#include "core/metrics.h"
#include "evaluate/matcher.h"
#include "formats/image.h"
#include "formats/pfm.h"
#include "formats/png16.h"
#include "formats/test_util.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <iostream>
#include <limits>
#include <string>

namespace panconvert {
namespace {

struct StereoSample {
  cv::Mat left, right;
  cv::Mat disparity;  // CV_32FC1 left disparity
  cv::Mat mask;       // CV_8UC1 evaluated pixels
};

// Disparity metrics of a stereo matcher's flow where both the GT and the
// prediction are valid; also the density of the prediction on the GT.
struct StereoResult {
  DisparityMetrics metrics;
  double density = 0.0;
};

StereoResult EvaluateStereo(const FlowField& flow, const StereoSample& s) {
  cv::Mat evaluated = s.mask & flow.valid;
  StereoResult result;
  result.metrics =
      EvaluateDisparity(FlowToDisparity(flow.flow, StereoReference::kLeft),
                        s.disparity,
                        evaluated);
  result.density = static_cast<double>(cv::countNonZero(evaluated)) /
                   cv::countNonZero(s.mask);
  return result;
}

void Print(const std::string& what, const StereoResult& r) {
  std::cout << what << ": EPE " << r.metrics.epe << " px, D1 " << r.metrics.d1
            << ", bad-1 " << r.metrics.bad_1 << ", bad-2 " << r.metrics.bad_2
            << ", bad-3 " << r.metrics.bad_3 << ", density " << r.density
            << "\n";
}

StereoSample LoadKittiStereo(const std::filesystem::path& root) {
  StereoSample s;
  s.left = ReadImage(root / "training/image_2/000046_10.png", cv::IMREAD_COLOR);
  s.right =
      ReadImage(root / "training/image_3/000046_10.png", cv::IMREAD_COLOR);
  const ScalarField gt =
      ReadKittiDisparityPng(root / "training/disp_occ_0/000046_10.png");
  s.disparity = gt.values;
  s.mask = gt.valid;
  return s;
}

StereoSample LoadMiddlebury(const std::filesystem::path& dir) {
  StereoSample s;
  s.left = ReadImage(dir / "im0.png", cv::IMREAD_COLOR);
  s.right = ReadImage(dir / "im1.png", cv::IMREAD_COLOR);
  s.disparity = ReadPfm(dir / "disp0GT.pfm").data;
  // mask0nocc.png: 255 = non-occluded (Middlebury's "nonocc" evaluation),
  // 128 = occluded, 0 = no GT. Infinite disparities are unknown.
  const cv::Mat nocc = ReadImage(dir / "mask0nocc.png", cv::IMREAD_GRAYSCALE);
  s.mask = (nocc == 255) & (s.disparity == s.disparity) &
           (s.disparity < std::numeric_limits<float>::infinity());
  return s;
}

TEST(InferenceRealData, KittiStereoSgbmAndDis) {
  PANCONVERT_REAL_SAMPLE(root, "kitti2015");
  const StereoSample s = LoadKittiStereo(root);
  const StereoResult sgbm =
      EvaluateStereo(MakeSgbmMatcher({.num_disparities = 192, .block_size = 5})
                         ->Match(s.left, s.right),
                     s);
  Print("KITTI 000046 SGBM", sgbm);
  // Measured: EPE 0.92 px, D1 2.6 %, density 0.87 of the GT pixels.
  EXPECT_GT(sgbm.metrics.count, 40000);
  EXPECT_LT(sgbm.metrics.epe, 2.0);
  EXPECT_LT(sgbm.metrics.d1, 0.08);
  EXPECT_GT(sgbm.density, 0.8);

  const FlowField dis_flow = MakeDisMatcher()->Match(s.left, s.right);
  const StereoResult dis = EvaluateStereo(dis_flow, s);
  Print("KITTI 000046 DIS", dis);
  // Measured: EPE 1.65 px, D1 7.6 %; dense.
  EXPECT_LT(dis.metrics.epe, 4.0);
  EXPECT_LT(dis.metrics.d1, 0.2);
  EXPECT_DOUBLE_EQ(dis.density, 1.0);
}

TEST(InferenceRealData, MiddleburyMotorcycleSgbmAndDis) {
  PANCONVERT_REAL_SAMPLE(dir, "middlebury2014/trainingQ/Motorcycle");
  const StereoSample s = LoadMiddlebury(dir);
  // calib.txt: ndisp = 70 at this resolution.
  const StereoResult sgbm =
      EvaluateStereo(MakeSgbmMatcher({.num_disparities = 80, .block_size = 5})
                         ->Match(s.left, s.right),
                     s);
  Print("Middlebury Motorcycle Q SGBM", sgbm);
  // Measured: EPE 0.73 px, bad-2 4.2 %, density 0.91.
  EXPECT_GT(sgbm.metrics.count, 200000);
  EXPECT_LT(sgbm.metrics.epe, 2.0);
  EXPECT_LT(sgbm.metrics.bad_2, 0.12);
  EXPECT_GT(sgbm.density, 0.8);

  const StereoResult dis =
      EvaluateStereo(MakeDisMatcher()->Match(s.left, s.right), s);
  Print("Middlebury Motorcycle Q DIS", dis);
  // Measured: EPE 1.55 px, bad-2 12.5 %.
  EXPECT_LT(dis.metrics.epe, 4.0);
  EXPECT_LT(dis.metrics.bad_2, 0.3);
}

TEST(InferenceRealData, KittiFlowDis) {
  PANCONVERT_REAL_SAMPLE(root, "kitti2015_flow");
  const cv::Mat img0 = ReadImage(root / "frame1.png", cv::IMREAD_COLOR);
  const cv::Mat img1 = ReadImage(root / "frame2.png", cv::IMREAD_COLOR);
  const FlowField gt = ReadKittiFlowPng(root / "flow_gt.png");
  const FlowField pred = MakeDisMatcher()->Match(img0, img1);
  const FlowMetrics m = EvaluateFlow(pred.flow, gt.flow, gt.valid);
  std::cout << "KITTI flow 000000 DIS: EPE " << m.epe << " px, Fl-all "
            << m.fl_all << ", >3px " << m.outlier_3px << "\n";
  // The zero-flow baseline on the same pixels: DIS must beat it clearly.
  const FlowMetrics zero = EvaluateFlow(
      cv::Mat(gt.flow.size(), CV_32FC2, cv::Scalar(0, 0)), gt.flow, gt.valid);
  std::cout << "KITTI flow 000000 zero flow: EPE " << zero.epe << " px\n";
  // DIS's coarse-to-fine search does not reach KITTI's largest motions (up
  // to 184 px here): measured EPE 38.2 px and Fl-all 54 % over all GT
  // pixels against 51.0 px for zero flow, but EPE 0.87 px and Fl 5.7 % where
  // |gt| < 10 px, which a swapped pair or flipped sign would not give.
  EXPECT_GT(m.count, 50000);
  EXPECT_LT(m.epe, 0.85 * zero.epe);
  EXPECT_LT(m.fl_all, 0.65);
  cv::Mat small(gt.flow.size(), CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < small.rows; ++y) {
    for (int x = 0; x < small.cols; ++x) {
      const cv::Vec2f f = gt.flow.at<cv::Vec2f>(y, x);
      if (gt.valid.at<uint8_t>(y, x) != 0 && std::hypot(f[0], f[1]) < 10.0f) {
        small.at<uint8_t>(y, x) = 255;
      }
    }
  }
  const FlowMetrics m_small = EvaluateFlow(pred.flow, gt.flow, small);
  std::cout << "KITTI flow 000000 DIS, |gt| < 10 px: EPE " << m_small.epe
            << " px, Fl " << m_small.fl_all << " on " << m_small.count
            << " px\n";
  EXPECT_GT(m_small.count, 10000);
  EXPECT_LT(m_small.epe, 1.5);
  EXPECT_LT(m_small.fl_all, 0.12);
}

}  // namespace
}  // namespace panconvert
