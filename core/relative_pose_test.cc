#include "core/relative_pose.h"

#include "core/depth_flow.h"
#include "core/metrics.h"
#include "core/sparse_matches.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <vector>

namespace panconvert {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

Matrix3d Rotation(double degrees, const Vector3d& axis) {
  return Eigen::AngleAxisd(degrees * std::numbers::pi / 180.0,
                           axis.normalized())
      .toRotationMatrix();
}

// An analytic scene in world coordinates: three spheres in front of a tilted
// plane. Planar depth of every pixel of a pinhole camera by ray intersection
// (the ray K^-1 [x, y, 1] has z = 1 in the camera, so its parameter is z).
struct Sphere {
  Vector3d centre;
  double radius;
};
const Sphere kSpheres[] = {
    {{-1.5, 0.5, 6.0}, 1.2}, {{1.8, -0.8, 7.5}, 1.5}, {{0.3, 1.2, 4.5}, 0.6}};
const Vector3d kPlaneNormal = Vector3d(0.2, -0.1, 1.0).normalized();
constexpr double kPlaneOffset = 10.0;  // n . X = offset

cv::Mat RenderDepth(const PinholeCamera& camera,
                    const Rigid3d& cam_from_world) {
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  const Vector3d origin = world_from_cam.translation;
  cv::Mat depth(camera.height, camera.width, CV_32FC1);
  for (int y = 0; y < camera.height; ++y) {
    for (int x = 0; x < camera.width; ++x) {
      const Vector3d ray_cam(
          (x - camera.cx) / camera.fx, (y - camera.cy) / camera.fy, 1.0);
      const Vector3d d = world_from_cam.rotation * ray_cam;
      double best = kInf;
      const double denom = kPlaneNormal.dot(d);
      if (denom > 0.0) {
        best = (kPlaneOffset - kPlaneNormal.dot(origin)) / denom;
      }
      for (const Sphere& s : kSpheres) {
        // |origin + t d - c|^2 = r^2.
        const Vector3d oc = origin - s.centre;
        const double a = d.squaredNorm();
        const double b = 2.0 * oc.dot(d);
        const double c = oc.squaredNorm() - s.radius * s.radius;
        const double disc = b * b - 4.0 * a * c;
        if (disc < 0.0) continue;
        const double t = (-b - std::sqrt(disc)) / (2.0 * a);
        if (t > 0.0 && t < best) best = t;
      }
      depth.at<float>(y, x) =
          std::isfinite(best) ? static_cast<float>(best) : 0.0f;
    }
  }
  return depth;
}

struct PosedPair {
  Rigid3d cam0_from_world;
  Rigid3d cam1_from_world;
};

std::vector<PosedPair> Pairs() {
  std::vector<PosedPair> pairs;
  const Rigid3d identity;
  pairs.push_back({identity, {Rotation(3.0, {0, 1, 0}), {-0.5, 0.0, 0.05}}});
  pairs.push_back({identity, {Rotation(4.0, {1, 2, 0}), {0.3, -0.3, 0.1}}});
  pairs.push_back(
      {identity, {Rotation(-5.0, {0.3, 1, 0.2}), {0.6, 0.1, -0.2}}});
  pairs.push_back({{Rotation(2.0, {1, 0, 0}), {0.1, 0.0, 0.0}},
                   {Rotation(-3.0, {0, 1, 1}), {-0.2, 0.4, 0.3}}});
  // Mostly forward motion (with enough sideways motion for PanMatch's
  // parallax gate to keep half the pixels).
  pairs.push_back({identity, {Rotation(8.0, {0, 0, 1}), {0.4, 0.0, 0.5}}});
  pairs.push_back({{Rotation(-4.0, {0, 1, 0}), {0.2, 0.1, 0.0}},
                   {Rotation(6.0, {0.1, 1, 0}), {-0.4, -0.1, 0.1}}});
  return pairs;
}

// The whole unified post-processing on GT flow of posed pairs (paper
// §conversion; PanMatch's flow2absdep and flow2pose): flow -> depth by least
// squares recovers the rendered depth, and FB consistency -> sparse matches
// -> essential RANSAC recovers the relative pose.
TEST(RelativePose, GroundTruthFlowRecoversDepthAndPose) {
  const PinholeCamera camera{.width = 320,
                             .height = 240,
                             .fx = 300.0,
                             .fy = 310.0,
                             .cx = 161.3,
                             .cy = 118.7};
  std::vector<double> pose_errors;
  for (const PosedPair& pair : Pairs()) {
    const cv::Mat depth0 = RenderDepth(camera, pair.cam0_from_world);
    const cv::Mat depth1 = RenderDepth(camera, pair.cam1_from_world);
    const Rigid3d cam1_from_cam0 =
        RelativePose(pair.cam1_from_world, pair.cam0_from_world);
    const Rigid3d cam0_from_cam1 = cam1_from_cam0.Inverse();
    const FlowField fwd =
        DepthPoseToFlow(
            camera, depth0, camera, cam1_from_cam0, DepthKind::kPlanarZ, depth1)
            .flow;
    const FlowField bwd =
        DepthPoseToFlow(
            camera, depth1, camera, cam0_from_cam1, DepthKind::kPlanarZ, depth0)
            .flow;
    ASSERT_GT(cv::countNonZero(fwd.valid), 0.7 * camera.width * camera.height);

    // Flow -> depth (eq. 5-7) with the parallax gate of PanMatch's code.
    const FlowToDepthResult depth =
        FlowPoseToDepth(fwd.flow, fwd.valid, camera, camera, cam1_from_cam0);
    ASSERT_GT(cv::countNonZero(depth.valid), 0.5 * cv::countNonZero(fwd.valid));
    const DepthMetrics dm = EvaluateDepth(depth.depth, depth0, depth.valid);
    EXPECT_LT(dm.abs_rel, 1e-4);

    // Flow -> matches -> pose.
    const SparseMatches matches = ExtractSparseMatches(fwd, bwd);
    ASSERT_GT(matches.size(), 500u);
    const RelativePoseResult pose =
        EstimateRelativePose(matches, camera, camera);
    ASSERT_TRUE(pose.success);
    EXPECT_GT(pose.num_inliers, 0.95 * static_cast<double>(matches.size()));
    const RelativePoseError error =
        ComputeRelativePoseError(pose.cam1_from_cam0, cam1_from_cam0);
    EXPECT_LT(error.max_deg(), 0.01);
    // recoverPose's cheirality test fixes the sign: the direction itself
    // agrees, not only up to sign.
    EXPECT_GT(pose.cam1_from_cam0.translation.dot(
                  cam1_from_cam0.translation.normalized()),
              0.999);
    pose_errors.push_back(error.max_deg());
    std::cout << "pair: " << matches.size() << " matches, depth AbsRel "
              << dm.abs_rel << ", pose error " << error.max_deg() << " deg\n";
  }
  const PoseAucMetrics auc = EvaluatePoseAuc(pose_errors);
  EXPECT_EQ(auc.count, 6);
  // AUC@5 = 100 % to within the residual errors (all < 0.01 deg of 5;
  // measured 0.99999).
  std::cout << "AUC@5 " << auc.auc_5 << ", @10 " << auc.auc_10 << ", @20 "
            << auc.auc_20 << "\n";
  EXPECT_GT(auc.auc_5, 0.9999);
  EXPECT_GT(auc.auc_20, auc.auc_5 - 1e-12);
}

TEST(RelativePose, RobustToOutliersAndFailsWithTooFewMatches) {
  const PinholeCamera camera{.width = 320,
                             .height = 240,
                             .fx = 300.0,
                             .fy = 300.0,
                             .cx = 159.5,
                             .cy = 119.5};
  const Rigid3d cam1_from_cam0{Rotation(5.0, {0.2, 1, 0}), {-0.5, 0.1, 0.1}};
  const cv::Mat depth0 = RenderDepth(camera, Rigid3d());
  const FlowField fwd =
      DepthPoseToFlow(
          camera, depth0, camera, cam1_from_cam0, DepthKind::kPlanarZ)
          .flow;
  SparseMatches matches;
  cv::RNG rng(42);
  for (int y = 4; y < camera.height; y += 8) {
    for (int x = 4; x < camera.width; x += 8) {
      if (fwd.valid.at<uint8_t>(y, x) == 0) continue;
      const cv::Vec2f f = fwd.flow.at<cv::Vec2f>(y, x);
      Vector2d p1(x + f[0], y + f[1]);
      // Every third match is an outlier (uniform over the image).
      if (matches.size() % 3 == 2) {
        p1 = Vector2d(rng.uniform(0.0, 319.0), rng.uniform(0.0, 239.0));
      }
      matches.points0.emplace_back(x, y);
      matches.points1.push_back(p1);
      matches.confidence.push_back(1.0);
    }
  }
  const RelativePoseResult pose = EstimateRelativePose(matches, camera, camera);
  ASSERT_TRUE(pose.success);
  EXPECT_LT(
      ComputeRelativePoseError(pose.cam1_from_cam0, cam1_from_cam0).max_deg(),
      0.05);
  EXPECT_LT(pose.num_inliers, 0.75 * static_cast<double>(matches.size()));
  EXPECT_GT(pose.num_inliers, 0.6 * static_cast<double>(matches.size()));
  ASSERT_EQ(pose.inlier_mask.size(), matches.size());
  EXPECT_EQ(pose.inlier_mask[2], 0);  // the first outlier

  SparseMatches few;
  for (int i = 0; i < 4; ++i) {
    few.points0.push_back(matches.points0[i]);
    few.points1.push_back(matches.points1[i]);
    few.confidence.push_back(1.0);
  }
  EXPECT_FALSE(EstimateRelativePose(few, camera, camera).success);
  few.points1.pop_back();
  EXPECT_THROW(EstimateRelativePose(few, camera, camera),
               std::invalid_argument);
}

TEST(RelativePose, ErrorIsTheLargerAngleWithTheTranslationSignFolded) {
  const Rigid3d truth{Matrix3d::Identity(), {1.0, 0.0, 0.0}};
  const Rigid3d rotated{Rotation(10.0, {0, 0, 1}), {0.0, 2.0, 0.0}};
  RelativePoseError e = ComputeRelativePoseError(rotated, truth);
  EXPECT_NEAR(e.rotation_deg, 10.0, 1e-9);
  EXPECT_NEAR(e.translation_deg, 90.0, 1e-9);
  EXPECT_NEAR(e.max_deg(), 90.0, 1e-9);
  // A translation at 170 degrees counts as 10 (the sign of E is ambiguous).
  const Rigid3d flipped{Matrix3d::Identity(),
                        {std::cos(170.0 * std::numbers::pi / 180.0),
                         std::sin(170.0 * std::numbers::pi / 180.0),
                         0.0}};
  e = ComputeRelativePoseError(flipped, truth);
  EXPECT_NEAR(e.rotation_deg, 0.0, 1e-12);
  EXPECT_NEAR(e.translation_deg, 10.0, 1e-9);
  EXPECT_THROW(ComputeRelativePoseError(Rigid3d(), truth),
               std::invalid_argument);
}

// Hand-worked AUC: errors {1, 3, failure}, threshold 5: trapezoids
// (0,0)-(1,1/3) = 1/6, (1,1/3)-(3,2/3) = 1, flat 2/3 over (3, 5) = 4/3:
// 2.5 / 5 = 0.5. Threshold 2: 1/6 + 1/3 = 0.5, / 2 = 0.25.
TEST(RelativePose, PoseAucByHand) {
  const std::vector<double> errors = {3.0, kInf, 1.0};
  EXPECT_NEAR(PoseAuc(errors, 5.0), 0.5, 1e-15);
  EXPECT_NEAR(PoseAuc(errors, 2.0), 0.25, 1e-15);
  EXPECT_NEAR(PoseAuc({3.0, std::nan(""), 1.0}, 5.0), 0.5, 1e-15);
  EXPECT_DOUBLE_EQ(PoseAuc({0.0, 0.0}, 5.0), 1.0);
  EXPECT_DOUBLE_EQ(PoseAuc({kInf}, 5.0), 0.0);
  EXPECT_TRUE(std::isnan(PoseAuc({}, 5.0)));
  EXPECT_THROW(PoseAuc({-1.0}, 5.0), std::invalid_argument);
  EXPECT_THROW(PoseAuc({1.0}, 0.0), std::invalid_argument);
  const PoseAucMetrics m = EvaluatePoseAuc(errors);
  EXPECT_EQ(m.count, 3);
  EXPECT_NEAR(m.auc_5, 0.5, 1e-15);
  // Threshold 10: 1/6 + 1 + (2/3) 7 = 35/6, / 10.
  EXPECT_NEAR(m.auc_10, 35.0 / 60.0, 1e-15);
  // Threshold 20: 1/6 + 1 + (2/3) 17 = 75/6, / 20.
  EXPECT_NEAR(m.auc_20, 75.0 / 120.0, 1e-15);
}

}  // namespace
}  // namespace panconvert
