// Exactness of disparity -> flow (core/disparity.h DisparityToFlow, also
// against DepthPoseToFlow on a rectified pair) and of flow + pose -> depth
// (core/depth_flow.h FlowPoseToDepth) against the independent ray caster, with
// their round trips (disparity -> flow -> disparity, flow -> depth -> flow).
// The bars are those of geometry_exactness_util.h.

#include "core/camera.h"
#include "core/depth_flow.h"
#include "core/disparity.h"
#include "core/pose.h"
#include "synth/ray_caster.h"
#include "tests/geometry_exactness_util.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace panconvert {
namespace {

using testing::Cam1FromCam0;
using testing::kEye0;
using testing::kFloatEps;
using testing::kFlowTolerancePx;
using testing::kTarget;
using testing::PoseCase;
using testing::PoseCases;
using testing::TestPinhole;
using testing::TiltShiftCamera;

StereoRig TestRig() {
  return StereoRig{
      TestPinhole(), LookAt(Vector3d(-0.1, -3.0, -1.5), kTarget), 0.3};
}

TEST(DisparityToFlow, MatchesRayCastStereoBothReferences) {
  const Scene scene = MakeDemoScene();
  const StereoRig rig = TestRig();
  for (const StereoReference ref :
       {StereoReference::kLeft, StereoReference::kRight}) {
    SCOPED_TRACE(ref == StereoReference::kLeft ? "left reference"
                                               : "right reference");
    const StereoResult stereo = StereoDisparity(scene, rig, ref);
    EXPECT_LT(stereo.max_abs_vertical, 1e-9) << "the rig is not rectified";
    cv::Mat disparity;
    stereo.disparity.convertTo(disparity, CV_32F);
    const FlowField flow = DisparityToFlow(disparity, ref);
    ASSERT_EQ(flow.flow.type(), CV_32FC2);
    ASSERT_EQ(flow.valid.type(), CV_8UC1);
    int compared = 0;
    double max_err = 0.0;
    double min_d = std::numeric_limits<double>::infinity();
    for (int y = 0; y < disparity.rows; ++y) {
      for (int x = 0; x < disparity.cols; ++x) {
        const bool truth_ok = stereo.valid.at<uint8_t>(y, x) == kValid;
        ASSERT_EQ(flow.valid.at<uint8_t>(y, x), truth_ok ? kValid : kInvalid)
            << "at (" << x << ", " << y << ")";
        const cv::Vec2f f = flow.flow.at<cv::Vec2f>(y, x);
        if (!truth_ok) {
          ASSERT_EQ(f, cv::Vec2f(0.0f, 0.0f));
          continue;
        }
        ++compared;
        min_d = std::min(min_d, stereo.disparity.at<double>(y, x));
        const cv::Vec2d e = stereo.correspondence.flow.at<cv::Vec2d>(y, x);
        max_err = std::max(max_err, std::hypot(f[0] - e[0], f[1] - e[1]));
        // Sign convention of DESIGN.md §2, exactly.
        ASSERT_EQ(f[0],
                  ref == StereoReference::kLeft ? -disparity.at<float>(y, x)
                                                : disparity.at<float>(y, x));
        ASSERT_EQ(f[1], 0.0f);
      }
    }
    std::printf(
        "[ measured ] DisparityToFlow %s: %d px, max |err| vs ray-cast flow %g "
        "px, "
        "min d %g\n",
        ref == StereoReference::kLeft ? "left" : "right",
        compared,
        max_err,
        min_d);
    EXPECT_GT(compared, disparity.rows * disparity.cols * 8 / 10);
    EXPECT_GT(min_d, 5.0) << "positive disparities on both sides";
    EXPECT_LE(max_err, kFlowTolerancePx);

    // Disparity -> flow -> disparity is the identity (a sign flip).
    const cv::Mat back = FlowToDisparity(flow.flow, ref);
    ASSERT_EQ(back.type(), CV_32FC1);
    for (int y = 0; y < disparity.rows; ++y) {
      for (int x = 0; x < disparity.cols; ++x) {
        ASSERT_EQ(back.at<float>(y, x), disparity.at<float>(y, x))
            << "at (" << x << ", " << y << ")";
      }
    }
    // Ray-cast flow -> disparity agrees with the ray-cast disparity.
    const cv::Mat from_flow =
        FlowToDisparity(stereo.correspondence.MaskedFlow(), ref);
    double max_d_err = 0.0;
    for (int y = 0; y < disparity.rows; ++y) {
      for (int x = 0; x < disparity.cols; ++x) {
        if (stereo.valid.at<uint8_t>(y, x) != kValid) continue;
        max_d_err = std::max(max_d_err,
                             std::abs(from_flow.at<float>(y, x) -
                                      stereo.disparity.at<double>(y, x)));
      }
    }
    EXPECT_LE(max_d_err, kFlowTolerancePx);
  }
}

// A rectified pair is also a posed pair: depth + pose -> flow must give the
// same (-d, 0) / (+d, 0) as the disparity route.
TEST(DisparityToFlow, AgreesWithDepthPoseToFlowOnRectifiedPair) {
  const Scene scene = MakeDemoScene();
  const StereoRig rig = TestRig();
  const RenderResult left = Render(scene, rig.Left());
  const StereoResult stereo =
      StereoDisparity(scene, rig, StereoReference::kLeft);
  const DepthToFlowResult posed =
      DepthPoseToFlow(rig.camera,
                      left.depth,
                      rig.camera,
                      Cam1FromCam0(rig.RightFromWorld(), rig.left_from_world),
                      DepthKind::kPlanarZ,
                      Render(scene, rig.Right()).depth);
  cv::Mat disparity;
  stereo.disparity.convertTo(disparity, CV_32F);
  const FlowField from_disparity =
      DisparityToFlow(disparity, StereoReference::kLeft);
  int compared = 0;
  double max_err = 0.0;
  for (int y = 0; y < disparity.rows; ++y) {
    for (int x = 0; x < disparity.cols; ++x) {
      if (posed.flow.valid.at<uint8_t>(y, x) != kValid ||
          from_disparity.valid.at<uint8_t>(y, x) != kValid) {
        continue;
      }
      ++compared;
      const cv::Vec2f a = posed.flow.flow.at<cv::Vec2f>(y, x);
      const cv::Vec2f b = from_disparity.flow.at<cv::Vec2f>(y, x);
      max_err = std::max(max_err,
                         std::hypot(double{a[0]} - b[0], double{a[1]} - b[1]));
    }
  }
  EXPECT_GT(compared, disparity.rows * disparity.cols * 8 / 10);
  EXPECT_LE(max_err, kFlowTolerancePx);
}

struct DepthStats {
  int gate_pass = 0;
  int truth_valid = 0;
  double max_rel_error = 0.0;
  double max_round_trip_px = 0.0;
  double max_round_trip_ulps = 0.0;  // in units of ulp(max(|u|, |v|, 1))
  int round_trip_compared = 0;
};

DepthStats CheckFlowPoseToDepth(const Camera& camera0,
                                const Camera& camera1,
                                const Rigid3d& cam1_from_world) {
  const Scene scene = MakeDemoScene();
  const Rigid3d cam0_from_world = LookAt(kEye0, kTarget);
  const RayCastCamera rc0(camera0, cam0_from_world);
  const RayCastCamera rc1(camera1, cam1_from_world);
  const RenderResult render0 = Render(scene, rc0);
  const CorrespondenceResult truth = Correspondence(scene, rc0, rc1);
  const Rigid3d cam1_from_cam0 = Cam1FromCam0(cam1_from_world, cam0_from_world);
  const cv::Mat flow = truth.MaskedFlow();
  const FlowToDepthResult depth =
      FlowPoseToDepth(flow, truth.valid, camera0, camera1, cam1_from_cam0);
  EXPECT_EQ(depth.depth.type(), CV_32FC1);
  EXPECT_EQ(depth.valid.type(), CV_8UC1);

  DepthStats stats;
  for (int y = 0; y < flow.rows; ++y) {
    for (int x = 0; x < flow.cols; ++x) {
      const bool truth_ok = truth.valid.at<uint8_t>(y, x) == kValid;
      const bool ok = depth.valid.at<uint8_t>(y, x) == kValid;
      stats.truth_valid += truth_ok;
      EXPECT_FALSE(ok && !truth_ok)
          << "valid depth from invalid flow at (" << x << ", " << y << ")";
      if (!ok) {
        EXPECT_EQ(depth.depth.at<float>(y, x), 0.0f);
        continue;
      }
      ++stats.gate_pass;
      const double exact = render0.depth64.at<double>(y, x);
      stats.max_rel_error =
          std::max(stats.max_rel_error,
                   std::abs(depth.depth.at<float>(y, x) - exact) / exact);
    }
  }

  // Flow -> depth -> flow: DepthPoseToFlow of the recovered depth (no target
  // depth: the occlusion test needs a target map) on pixels valid in both.
  const DepthToFlowResult again = DepthPoseToFlow(
      camera0, depth.depth, camera1, cam1_from_cam0, DepthKind::kPlanarZ);
  for (int y = 0; y < flow.rows; ++y) {
    for (int x = 0; x < flow.cols; ++x) {
      if (depth.valid.at<uint8_t>(y, x) != kValid) continue;
      // Every recovered depth reprojects in view (the flow came from there);
      // only a target exactly on the border may round out.
      if (again.flow.valid.at<uint8_t>(y, x) != kValid) continue;
      ++stats.round_trip_compared;
      const cv::Vec2f a = flow.at<cv::Vec2f>(y, x);
      const cv::Vec2f b = again.flow.flow.at<cv::Vec2f>(y, x);
      const double err = std::hypot(double{a[0]} - b[0], double{a[1]} - b[1]);
      const double scale = std::max({1.0,
                                     std::abs(double{a[0]}),
                                     std::abs(double{a[1]}),
                                     x + std::abs(double{a[0]}),
                                     y + std::abs(double{a[1]})});
      stats.max_round_trip_px = std::max(stats.max_round_trip_px, err);
      stats.max_round_trip_ulps =
          std::max(stats.max_round_trip_ulps, err / (scale * kFloatEps));
    }
  }
  return stats;
}

TEST(FlowPoseToDepth, ExactFlowGivesRayCastDepthAndRoundTrips) {
  const std::vector<std::pair<Camera, Camera>> cameras = {
      {TestPinhole(), TestPinhole()},
      {TiltShiftCamera(), TiltShiftCamera()},
      {TestPinhole(160, 120), TiltShiftCamera(128, 96)},
  };
  for (const auto& [camera0, camera1] : cameras) {
    for (const PoseCase& pose : PoseCases()) {
      if (std::string(pose.name) == "pure_rotation") continue;  // degenerate
      SCOPED_TRACE(std::string(pose.name) + ", models " +
                   std::to_string(camera0.index()) + "/" +
                   std::to_string(camera1.index()));
      const DepthStats stats =
          CheckFlowPoseToDepth(camera0, camera1, pose.cam1_from_world);
      std::printf(
          "[ measured ] FlowPoseToDepth %s models %zu/%zu: %d/%d pass the "
          "parallax gate, "
          "max rel depth error %g; round trip %d px, max %g px (%g float "
          "ulps)\n",
          pose.name,
          camera0.index(),
          camera1.index(),
          stats.gate_pass,
          stats.truth_valid,
          stats.max_rel_error,
          stats.round_trip_compared,
          stats.max_round_trip_px,
          stats.max_round_trip_ulps);
      // The parallax gate (A_u^2 + A_v^2 > 0.4 fx) keeps most pixels here.
      EXPECT_GT(stats.gate_pass, stats.truth_valid / 3)
          << "too few pixels pass the parallax gate";
      EXPECT_GT(stats.truth_valid, 160 * 120 / 4);
      EXPECT_LE(stats.max_rel_error, 1e-5);
      EXPECT_GE(stats.round_trip_compared, stats.gate_pass - 16);
      // Float precision: the stored flow (float32) and depth (float32) each
      // carry a relative rounding of 2^-24; the round trip stays within a few
      // ulps of the pixel coordinates involved.
      EXPECT_LE(stats.max_round_trip_ulps, 8.0);
      EXPECT_LE(stats.max_round_trip_px, 1e-4);
    }
  }
}

TEST(FlowPoseToDepth, PureRotationIsDegenerateEverywhere) {
  const Scene scene = MakeDemoScene();
  const Rigid3d cam0 = LookAt(kEye0, kTarget);
  const Rigid3d cam1 = LookAt(kEye0, Vector3d(0.4, 0.2, 2.0));
  const RayCastCamera rc0(TestPinhole(), cam0);
  const RayCastCamera rc1(TestPinhole(), cam1);
  const CorrespondenceResult truth = Correspondence(scene, rc0, rc1);
  ASSERT_GT(cv::countNonZero(truth.valid), 160 * 120 / 2);
  const FlowToDepthResult depth = FlowPoseToDepth(truth.MaskedFlow(),
                                                  truth.valid,
                                                  TestPinhole(),
                                                  TestPinhole(),
                                                  Cam1FromCam0(cam1, cam0));
  // No translation: no parallax, no depth (and no made-up value).
  EXPECT_EQ(cv::countNonZero(depth.valid), 0);
}

TEST(FlowPoseToDepth, NonFiniteFlowIsInvalid) {
  const Camera camera = TestPinhole(32, 24);
  const Rigid3d pose{Matrix3d::Identity(), Vector3d(-0.3, 0.0, 0.0)};
  // Fronto-parallel plane at z = 2: u = -fx * 0.3 / 2.
  const float u =
      static_cast<float>(-std::get<PinholeCamera>(camera).fx * 0.3 / 2.0);
  cv::Mat flow(24, 32, CV_32FC2, cv::Scalar(u, 0.0f));
  flow.at<cv::Vec2f>(5, 5) = {std::numeric_limits<float>::quiet_NaN(), 0.0f};
  flow.at<cv::Vec2f>(5, 6) = {std::numeric_limits<float>::infinity(), 0.0f};
  flow.at<cv::Vec2f>(5, 7) = {u, std::numeric_limits<float>::quiet_NaN()};
  const FlowToDepthResult r =
      FlowPoseToDepth(flow, cv::Mat(), camera, camera, pose);
  for (int x : {5, 6, 7}) {
    EXPECT_EQ(r.valid.at<uint8_t>(5, x), kInvalid) << "column " << x;
    EXPECT_EQ(r.depth.at<float>(5, x), 0.0f);
  }
  EXPECT_EQ(r.valid.at<uint8_t>(10, 10), kValid);
  EXPECT_NEAR(r.depth.at<float>(10, 10), 2.0f, 2e-6);
}

}  // namespace
}  // namespace panconvert
