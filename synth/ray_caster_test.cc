#include "synth/ray_caster.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace panconvert {
namespace {

constexpr double kPi = std::numbers::pi;

PinholeCamera TestPinhole(int width = 160, int height = 120) {
  PinholeCamera camera;
  camera.width = width;
  camera.height = height;
  camera.fx = 150.0;
  camera.fy = 150.0;
  camera.cx = (width - 1) / 2.0;
  camera.cy = (height - 1) / 2.0;
  return camera;
}

// cam_from_world of a camera with identity orientation centred at `centre`.
Rigid3d TranslatedCamera(const Vector3d& centre) {
  return Rigid3d{Matrix3d::Identity(), -centre};
}

Scene FrontoPlaneScene(double z) {
  Scene scene;
  scene.Add(PlaneShape{Vector3d(0.0, 0.0, z), Vector3d(0.0, 0.0, -1.0)},
            Vector3d(0.8, 0.6, 0.4));
  return scene;
}

uint8_t Status(CorrespondenceStatus status) {
  return static_cast<uint8_t>(status);
}

TEST(RayCaster, FrontoParallelPlaneHasConstantDepthAndAnalyticFlow) {
  const double z = 5.0;
  const Scene scene = FrontoPlaneScene(z);
  const PinholeCamera k = TestPinhole();
  const RayCastCamera cam0(k, Rigid3d());
  const Vector3d c1(0.2, -0.1, 0.3);
  const RayCastCamera cam1(k, TranslatedCamera(c1));

  const RenderResult render = Render(scene, cam0);
  const CorrespondenceResult corr = Correspondence(scene, cam0, cam1);
  int valid = 0;
  int out_of_view = 0;
  for (int row = 0; row < k.height; ++row) {
    for (int col = 0; col < k.width; ++col) {
      ASSERT_EQ(render.primitive.at<int32_t>(row, col), 0);
      ASSERT_NEAR(render.depth64.at<double>(row, col), z, 1e-12)
          << "at (" << col << ", " << row << ")";
      ASSERT_EQ(render.depth.at<float>(row, col), 5.0f);
      const double rx = (col - k.cx) / k.fx;
      const double ry = (row - k.cy) / k.fy;
      ASSERT_NEAR(render.distance64.at<double>(row, col),
                  z * std::sqrt(1.0 + rx * rx + ry * ry),
                  1e-12);
      // Hand-computed: X = z (rx, ry, 1); X1 = X - c1; p1 = f X1 / X1.z + c.
      const double x1 = k.fx * (z * rx - c1.x()) / (z - c1.z()) + k.cx;
      const double y1 = k.fy * (z * ry - c1.y()) / (z - c1.z()) + k.cy;
      const cv::Vec2d f = corr.flow.at<cv::Vec2d>(row, col);
      ASSERT_NEAR(f[0], x1 - col, 1e-10) << "at (" << col << ", " << row << ")";
      ASSERT_NEAR(f[1], y1 - row, 1e-10) << "at (" << col << ", " << row << ")";
      const bool in_view =
          x1 >= 0.0 && y1 >= 0.0 && x1 <= k.width - 1.0 && y1 <= k.height - 1.0;
      const uint8_t expected = in_view
                                   ? Status(CorrespondenceStatus::kValid)
                                   : Status(CorrespondenceStatus::kOutOfView);
      ASSERT_EQ(corr.status.at<uint8_t>(row, col), expected)
          << "at (" << col << ", " << row << ")";
      ASSERT_EQ(corr.valid.at<uint8_t>(row, col), in_view ? kValid : kInvalid);
      (in_view ? valid : out_of_view)++;
    }
  }
  // The translation (0.2, -0.1) at z = 4.7 shifts by (-6.4, +3.2) px minus a
  // zoom: both kinds of pixel occur.
  EXPECT_GT(valid, 15000);
  EXPECT_GT(out_of_view, 500);
}

TEST(RayCaster, SphereDepthAtCentrePixelAndOffAxis) {
  Scene scene;
  const Vector3d centre(0.0, 0.0, 4.0);
  const double radius = 1.0;
  scene.Add(SphereShape{centre, radius}, Vector3d(0.9, 0.9, 0.2));
  // Odd size: the principal point (80, 60) is a pixel centre.
  const PinholeCamera k = TestPinhole(161, 121);
  const RayCastCamera cam(k, Rigid3d());
  const RenderResult render = Render(scene, cam);
  EXPECT_NEAR(render.depth64.at<double>(60, 80), 3.0, 1e-12);
  EXPECT_NEAR(render.distance64.at<double>(60, 80), 3.0, 1e-12);
  EXPECT_EQ(render.primitive.at<int32_t>(60, 80), 0);

  // Off axis: t along the unit ray u solves |t u - c|^2 = r^2, nearer root.
  const int col = 100;
  const int row = 70;
  const Vector3d ray((col - k.cx) / k.fx, (row - k.cy) / k.fy, 1.0);
  const Vector3d unit = ray.normalized();
  const double b = unit.dot(centre);
  const double t =
      b - std::sqrt(b * b - centre.squaredNorm() + radius * radius);
  EXPECT_NEAR(render.distance64.at<double>(row, col), t, 1e-12);
  EXPECT_NEAR(render.depth64.at<double>(row, col), t * unit.z(), 1e-12);

  // The sphere subtends asin(1/4) around the axis; beyond it there is no hit.
  const double edge_px = k.fx * std::tan(std::asin(radius / 4.0));  // ~38.7
  EXPECT_EQ(render.primitive.at<int32_t>(60, 80 + 37), 0);
  EXPECT_EQ(render.primitive.at<int32_t>(60, 80 + 40), -1) << edge_px;
  EXPECT_TRUE(std::isinf(render.depth.at<float>(60, 120)));
  EXPECT_TRUE(std::isinf(render.distance.at<float>(60, 120)));
  EXPECT_TRUE(std::isnan(render.points.at<cv::Vec3d>(60, 120)[0]));
  const cv::Vec3b bg = render.image.at<cv::Vec3b>(60, 120);
  EXPECT_EQ(bg,
            cv::Vec3b(static_cast<uint8_t>(std::lround(0.08 * 255)),
                      static_cast<uint8_t>(std::lround(0.05 * 255)),
                      static_cast<uint8_t>(std::lround(0.05 * 255))));
}

TEST(RayCaster, PosedBoxAndRectangleDepths) {
  Scene scene;
  // Cube rotated 45 degrees about y: the optical axis meets a vertical edge
  // at z = 4 - 0.5 sqrt(2).
  const Matrix3d rot =
      Eigen::AngleAxisd(kPi / 4.0, Vector3d::UnitY()).toRotationMatrix();
  scene.Add(
      BoxShape{Rigid3d{rot, Vector3d(0.0, 0.0, 4.0)}, Vector3d(0.5, 0.5, 0.5)},
      Vector3d(0.3, 0.8, 0.3));
  const RayCastCamera cam(TestPinhole(161, 121), Rigid3d());
  RenderResult render = Render(scene, cam);
  EXPECT_NEAR(
      render.depth64.at<double>(60, 80), 4.0 - 0.5 * std::sqrt(2.0), 1e-12);
  // One pixel right of the edge the ray hits the face x_box + z_box = ...:
  // the face through the edge point (0, 0, 4 - s) with normal (1, 0, -1)/sqrt2.
  {
    const double rx = 1.0 / 150.0;
    const double z_edge = 4.0 - 0.5 * std::sqrt(2.0);
    // Plane x - z = -z_edge  =>  z (rx - 1) = -z_edge.
    EXPECT_NEAR(render.depth64.at<double>(60, 81), z_edge / (1.0 - rx), 1e-12);
  }

  Scene rect_scene;
  rect_scene.Add(RectangleShape{Vector3d(0.0, 0.0, 3.0),
                                Vector3d(0.6, 0.0, 0.3),
                                Vector3d(0.0, 0.4, 0.0)},
                 Vector3d(0.5, 0.5, 0.9));
  render = Render(rect_scene, cam);
  EXPECT_NEAR(render.depth64.at<double>(60, 80), 3.0, 1e-12);
  // Plane through (0,0,3) containing (0.6,0,0.3) and (0,1,0): z = 3 + x / 2.
  // Pixel column 100 (rx = 20/150): z = 3 / (1 - rx / 2).
  EXPECT_NEAR(render.depth64.at<double>(60, 100),
              3.0 / (1.0 - (20.0 / 150.0) / 2.0),
              1e-12);
  // Vertical extent |y| <= 0.4 at z = 3: rows beyond 60 +- 20 see nothing.
  EXPECT_EQ(render.primitive.at<int32_t>(60 + 19, 80), 0);
  EXPECT_EQ(render.primitive.at<int32_t>(60 + 21, 80), -1);
}

TEST(RayCaster, BoxOccludesPlaneBehindIt) {
  Scene scene;
  scene.Add(PlaneShape{Vector3d(0.0, 0.0, 6.0), Vector3d(0.0, 0.0, -1.0)},
            Vector3d(0.6, 0.6, 0.6));
  scene.Add(BoxShape{Rigid3d{Matrix3d::Identity(), Vector3d(0.0, 0.0, 3.0)},
                     Vector3d(0.5, 0.5, 0.5)},
            Vector3d(0.9, 0.2, 0.2));
  const PinholeCamera k = TestPinhole();
  const RayCastCamera cam0(k, Rigid3d());
  const RayCastCamera cam1(k, TranslatedCamera(Vector3d(1.5, 0.0, 0.0)));
  const CorrespondenceResult corr = Correspondence(scene, cam0, cam1);
  const RenderResult render0 = Render(scene, cam0);

  // Column 43: plane point x = (43 - 79.5) / 150 * 6 = -1.46 at z = 6. From
  // camera 1 at x = 1.5 the segment reaches the box (|x| <= 0.5 between
  // z = 2.5 and 3.5), and the point is in camera 1's view: occluded.
  EXPECT_EQ(render0.primitive.at<int32_t>(60, 43), 0);
  EXPECT_EQ(corr.status.at<uint8_t>(60, 43),
            Status(CorrespondenceStatus::kOccluded));
  EXPECT_EQ(corr.valid.at<uint8_t>(60, 43), kInvalid);
  // Its geometric flow is still reported: x1 = 79.5 + 150 (-1.46 - 1.5) / 6.
  const double x_plane = (43 - k.cx) / k.fx * 6.0;
  EXPECT_NEAR(corr.flow.at<cv::Vec2d>(60, 43)[0],
              k.cx + k.fx * (x_plane - 1.5) / 6.0 - 43.0,
              1e-10);
  // Column 20: x = -2.38 projects to x1 = -17.5: out of view.
  EXPECT_EQ(corr.status.at<uint8_t>(60, 20),
            Status(CorrespondenceStatus::kOutOfView));
  // Column 115: x = 1.42; the segment from camera 1 stays near x = 1.5.
  EXPECT_EQ(corr.status.at<uint8_t>(60, 115),
            Status(CorrespondenceStatus::kValid));
  // The box's front face covers columns 50..109 at z = 2.5. Camera 1 sees its
  // centre at x1 = 79.5 - 150 * 1.5 / 2.5 = -10.5 (out of view), but column
  // 106 (x = 0.44) at x1 = 15.9, unobstructed.
  EXPECT_EQ(render0.primitive.at<int32_t>(60, 80), 1);
  EXPECT_NEAR(render0.depth64.at<double>(60, 80), 2.5, 1e-12);
  EXPECT_EQ(corr.status.at<uint8_t>(60, 80),
            Status(CorrespondenceStatus::kOutOfView));
  EXPECT_EQ(corr.status.at<uint8_t>(60, 106),
            Status(CorrespondenceStatus::kValid));

  // Brute force along row 60: a plane pixel is occluded iff it is in view of
  // camera 1 and the segment to camera 1 passes through the box's square
  // |x| <= 0.5, 2.5 <= z <= 3.5 (y ~ 0 inside the box's height).
  int occluded = 0;
  for (int col = 0; col < k.width; ++col) {
    if (render0.primitive.at<int32_t>(60, col) != 0) continue;
    const Vector3d x_world(render0.points.at<cv::Vec3d>(60, col)[0],
                           render0.points.at<cv::Vec3d>(60, col)[1],
                           render0.points.at<cv::Vec3d>(60, col)[2]);
    const double x1 = k.cx + k.fx * (x_world.x() - 1.5) / x_world.z();
    if (!(x1 >= 0.0 && x1 <= k.width - 1.0)) continue;
    bool blocked = false;
    for (int i = 0; i <= 10000 && !blocked; ++i) {
      const double s = i / 10000.0;
      const Vector3d q =
          Vector3d(1.5, 0.0, 0.0) + s * (x_world - Vector3d(1.5, 0, 0));
      blocked = std::abs(q.x()) < 0.5 && q.z() > 2.5 && q.z() < 3.5;
    }
    const uint8_t expected = blocked ? Status(CorrespondenceStatus::kOccluded)
                                     : Status(CorrespondenceStatus::kValid);
    EXPECT_EQ(corr.status.at<uint8_t>(60, col), expected) << "column " << col;
    occluded += blocked;
  }
  EXPECT_GT(occluded, 5);
}

TEST(RayCaster, CorrespondenceMarksPointsBehindTarget) {
  const Scene scene = FrontoPlaneScene(5.0);
  const PinholeCamera k = TestPinhole();
  const RayCastCamera cam0(k, Rigid3d());
  // Camera 1 at z = 10 looking back toward -z (rotation by pi about y): the
  // plane is in front of it; a camera at z = 10 looking along +z sees it
  // behind.
  const Rigid3d forward_from_world = TranslatedCamera(Vector3d(0.0, 0.0, 10.0));
  const CorrespondenceResult behind =
      Correspondence(scene, cam0, RayCastCamera(k, forward_from_world));
  EXPECT_EQ(cv::countNonZero(behind.status !=
                             Status(CorrespondenceStatus::kBehindTarget)),
            0);
  EXPECT_EQ(cv::countNonZero(behind.valid), 0);
  const Rigid3d back =
      LookAt(Vector3d(0.0, 0.0, 10.0), Vector3d(0.0, 0.0, 0.0));
  const CorrespondenceResult facing =
      Correspondence(scene, cam0, RayCastCamera(k, back));
  EXPECT_EQ(cv::countNonZero(facing.status ==
                             Status(CorrespondenceStatus::kBehindTarget)),
            0);
  EXPECT_GT(cv::countNonZero(facing.valid), 10000);
}

TEST(RayCaster, HypersimStandardCameraMatchesEquivalentPinhole) {
  const int w = 160;
  const int h = 120;
  const double tan_half_x = std::tan(kPi / 6.0);
  const double tan_half_y = tan_half_x * h / w;
  HypersimCamera hypersim;
  hypersim.width = w;
  hypersim.height = h;
  hypersim.cam_from_uv = Vector3d(tan_half_x, tan_half_y, -1.0).asDiagonal();
  PinholeCamera pinhole;
  pinhole.width = w;
  pinhole.height = h;
  pinhole.fx = w / 2.0 / tan_half_x;
  pinhole.fy = h / 2.0 / tan_half_y;
  pinhole.cx = (w - 1) / 2.0;
  pinhole.cy = (h - 1) / 2.0;
  const Rigid3d pose =
      LookAt(Vector3d(0.3, -2.5, -1.0), Vector3d(0.0, 0.0, 2.0));
  const RayCastCamera a(hypersim, pose);
  const RayCastCamera b(pinhole, pose);
  double max_ray = 0.0;
  for (int row = 0; row < h; ++row) {
    for (int col = 0; col < w; ++col) {
      const PixelRay ra = a.Ray(col, row);
      const PixelRay rb = b.Ray(col, row);
      max_ray = std::max(max_ray, (ra.world - rb.world).norm());
      max_ray = std::max(max_ray, (ra.camera - rb.camera).norm());
    }
  }
  EXPECT_LT(max_ray, 1e-14);
  // Both rays have OpenCV z = 1 here, so they agree unnormalised.
  const Scene scene = MakeDemoScene();
  const RenderResult ra = Render(scene, a);
  const RenderResult rb = Render(scene, b);
  double max_depth = 0.0;
  for (int row = 0; row < h; ++row) {
    for (int col = 0; col < w; ++col) {
      ASSERT_EQ(ra.primitive.at<int32_t>(row, col),
                rb.primitive.at<int32_t>(row, col));
      max_depth = std::max(max_depth,
                           std::abs(ra.depth64.at<double>(row, col) -
                                    rb.depth64.at<double>(row, col)));
    }
  }
  EXPECT_LT(max_depth, 1e-12);
  const Vector3d point(0.4, -0.3, 2.5);
  const PointProjection pa = a.ProjectPoint(point);
  const PointProjection pb = b.ProjectPoint(point);
  EXPECT_TRUE(pa.in_front && pb.in_front);
  EXPECT_LT((pa.pixel - pb.pixel).norm(), 1e-10);
}

// ProjectPoint (Cramer's rule) inverts Ray for both models, including a
// tilt-shift Hypersim camera whose third row is not (0, 0, -1).
TEST(RayCaster, ProjectPointInvertsPixelRay) {
  HypersimCamera tilt;
  tilt.width = 160;
  tilt.height = 120;
  tilt.cam_from_uv << 0.58, 0.01, -0.07, 0.0, 0.43, 0.09, 0.05, -0.1, -1.0;
  PinholeCamera pinhole = TestPinhole();
  pinhole.fx = 140.0;
  pinhole.fy = 145.0;
  pinhole.cx = 83.2;
  pinhole.cy = 57.4;
  const Rigid3d pose =
      LookAt(Vector3d(0.5, -2.0, -1.0), Vector3d(0.1, 0.2, 2.0));
  for (const Camera& model : {Camera(pinhole), Camera(tilt)}) {
    const RayCastCamera cam(model, pose);
    double max_err = 0.0;
    for (double y = -3.0; y <= 125.0; y += 7.3) {
      for (double x = -5.0; x <= 170.0; x += 9.1) {
        const PixelRay ray = cam.Ray(x, y);
        for (double t : {0.5, 2.0, 17.0}) {
          const PointProjection p =
              cam.ProjectPoint(cam.centre() + t * ray.world);
          ASSERT_TRUE(p.in_front);
          max_err = std::max(max_err, (p.pixel - Vector2d(x, y)).norm());
          EXPECT_NEAR(p.z, t * ray.camera.z(), 1e-12 * t);
        }
        EXPECT_FALSE(cam.ProjectPoint(cam.centre() - 2.0 * ray.world).in_front);
      }
    }
    EXPECT_LT(max_err, 1e-10) << "model " << model.index();
    // The pixel ray is expressed in OpenCV axes: z > 0 over the image.
    EXPECT_GT(cam.Ray(0, 0).camera.z(), 0.0);
    EXPECT_GT(cam.Ray(159, 119).camera.z(), 0.0);
  }
  // Hypersim axes -> OpenCV: u = v = 0 is (M02, -M12, -M22) for this M, at
  // the pixel centre x = (W - 1) / 2, y = (H - 1) / 2.
  const PixelRay centre_ray = RayCastCamera(tilt, Rigid3d()).Ray(79.5, 59.5);
  EXPECT_LT((centre_ray.camera - Vector3d(-0.07, -0.09, 1.0)).norm(), 1e-15);
}

TEST(RayCaster, PointFromStoredDepthRecoversHitPoints) {
  HypersimCamera tilt;
  tilt.width = 96;
  tilt.height = 72;
  tilt.cam_from_uv << 0.6, 0.02, -0.05, 0.0, 0.45, 0.08, 0.05, -0.1, -1.0;
  const Scene scene = MakeDemoScene();
  const RayCastCamera cam(
      tilt, LookAt(Vector3d(0.0, -3.0, -1.5), Vector3d(0.0, 0.0, 2.0)));
  const RenderResult render = Render(scene, cam);
  int hits = 0;
  for (int row = 0; row < tilt.height; ++row) {
    for (int col = 0; col < tilt.width; ++col) {
      if (render.primitive.at<int32_t>(row, col) < 0) continue;
      ++hits;
      const cv::Vec3d p = render.points.at<cv::Vec3d>(row, col);
      const Vector3d expected(p[0], p[1], p[2]);
      const Vector3d from_z = cam.PointFromDepth(
          col, row, render.depth64.at<double>(row, col), DepthKind::kPlanarZ);
      const Vector3d from_r =
          cam.PointFromDepth(col,
                             row,
                             render.distance64.at<double>(row, col),
                             DepthKind::kRayDistance);
      ASSERT_LT((from_z - expected).norm(), 1e-12);
      ASSERT_LT((from_r - expected).norm(), 1e-12);
    }
  }
  EXPECT_EQ(hits, tilt.width * tilt.height) << "the demo scene fills this view";
}

TEST(RayCaster, ProjectDepthMapAgreesWithCorrespondence) {
  const Scene scene = MakeDemoScene();
  const PinholeCamera k = TestPinhole();
  const RayCastCamera cam0(
      k, LookAt(Vector3d(0.0, -3.0, -1.5), Vector3d(0.0, 0.0, 2.0)));
  const RayCastCamera cam1(
      k, LookAt(Vector3d(0.4, -2.8, -1.3), Vector3d(0.1, 0.0, 2.0)));
  const RenderResult render = Render(scene, cam0);
  const CorrespondenceResult corr = Correspondence(scene, cam0, cam1);
  for (const DepthKind kind : {DepthKind::kPlanarZ, DepthKind::kRayDistance}) {
    const DepthProjectionResult proj = ProjectDepthMap(
        cam0,
        kind == DepthKind::kPlanarZ ? render.depth64 : render.distance64,
        kind,
        cam1);
    double max_err = 0.0;
    int compared = 0;
    for (int row = 0; row < k.height; ++row) {
      for (int col = 0; col < k.width; ++col) {
        const uint8_t s = corr.status.at<uint8_t>(row, col);
        const uint8_t expected = s == Status(CorrespondenceStatus::kOccluded)
                                     ? Status(CorrespondenceStatus::kValid)
                                     : s;
        ASSERT_EQ(proj.status.at<uint8_t>(row, col), expected);
        if (s != Status(CorrespondenceStatus::kValid)) continue;
        ++compared;
        const cv::Vec2d d = proj.flow.at<cv::Vec2d>(row, col) -
                            corr.flow.at<cv::Vec2d>(row, col);
        max_err = std::max(max_err, std::hypot(d[0], d[1]));
      }
    }
    EXPECT_GT(compared, k.width * k.height / 2);
    EXPECT_LT(max_err, 1e-9);
  }
}

TEST(RayCaster, RectifiedStereoDisparityIsFocalTimesBaselineOverDepth) {
  const double z = 5.0;
  const Scene scene = FrontoPlaneScene(z);
  StereoRig rig;
  rig.camera = TestPinhole();
  rig.left_from_world = Rigid3d();
  rig.baseline = 0.25;
  const double expected = rig.camera.fx * rig.baseline / z;  // 7.5 px
  EXPECT_LT((rig.Right().centre() - Vector3d(0.25, 0.0, 0.0)).norm(), 1e-15);
  for (const StereoReference ref :
       {StereoReference::kLeft, StereoReference::kRight}) {
    const StereoResult stereo = StereoDisparity(scene, rig, ref);
    EXPECT_LT(stereo.max_abs_vertical, 1e-12);
    int valid = 0;
    for (int row = 0; row < rig.camera.height; ++row) {
      for (int col = 0; col < rig.camera.width; ++col) {
        // Left reference: x_right = x - 7.5 is in view iff x >= 7.5; right
        // reference: x_left = x + 7.5 <= 159 iff x <= 151.5.
        const bool in_view =
            ref == StereoReference::kLeft ? col >= 7.5 : col <= 151.5;
        ASSERT_EQ(stereo.valid.at<uint8_t>(row, col),
                  in_view ? kValid : kInvalid)
            << "reference " << static_cast<int>(ref) << " at (" << col << ", "
            << row << "), status "
            << static_cast<int>(stereo.status.at<uint8_t>(row, col));
        if (!in_view) {
          ASSERT_EQ(stereo.disparity.at<double>(row, col), 0.0);
          continue;
        }
        ++valid;
        ASSERT_NEAR(stereo.disparity.at<double>(row, col), expected, 1e-10);
        const double u = stereo.correspondence.flow.at<cv::Vec2d>(row, col)[0];
        ASSERT_NEAR(
            u, ref == StereoReference::kLeft ? -expected : expected, 1e-10);
      }
    }
    EXPECT_EQ(valid, 152 * 120);
  }
}

TEST(RayCaster, RenderIsDeterministicAndTextured) {
  const Scene scene = MakeDemoScene();
  const RayCastCamera cam(
      TestPinhole(),
      LookAt(Vector3d(0.0, -3.0, -1.5), Vector3d(0.0, 0.0, 2.0)));
  const RenderResult a = Render(scene, cam);
  const RenderResult b = Render(scene, cam);
  EXPECT_EQ(cv::norm(a.image, b.image, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.depth, b.depth, cv::NORM_INF), 0.0);
  // Every primitive is in view and the image has texture everywhere.
  for (int id = 0; id < static_cast<int>(scene.primitives.size()); ++id) {
    EXPECT_GT(cv::countNonZero(a.primitive == id), 100) << "primitive " << id;
  }
  cv::Mat grey;
  cv::Mat channels[3];
  cv::split(a.image, channels);
  channels[1].convertTo(grey, CV_64F);
  cv::Mat dx;
  cv::Mat shifted = grey(cv::Rect(1, 0, grey.cols - 1, grey.rows));
  cv::Mat base = grey(cv::Rect(0, 0, grey.cols - 1, grey.rows));
  cv::absdiff(shifted, base, dx);
  EXPECT_GT(cv::mean(dx)[0], 3.0)
      << "texture has too little horizontal contrast";
  // Geometry-only renders skip the texture and nothing else.
  const RenderResult g = Render(scene, cam, RenderOptions{.image = false});
  EXPECT_TRUE(g.image.empty());
  EXPECT_EQ(cv::norm(a.depth64, g.depth64, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::countNonZero(a.primitive != g.primitive), 0);
  // Texture parameters are a pure function of (colour, seed).
  const Texture t1 = Texture::FromSeed(Vector3d(0.5, 0.5, 0.5), 7);
  const Texture t2 = Texture::FromSeed(Vector3d(0.5, 0.5, 0.5), 7);
  const Texture t3 = Texture::FromSeed(Vector3d(0.5, 0.5, 0.5), 8);
  const Vector3d p(0.3, -0.7, 2.2);
  EXPECT_EQ(t1.Evaluate(p), t2.Evaluate(p));
  EXPECT_NE(t1.Evaluate(p), t3.Evaluate(p));
}

TEST(RayCaster, RejectsBadCameras) {
  PinholeCamera zero_focal = TestPinhole();
  zero_focal.fx = 0.0;
  EXPECT_THROW(RayCastCamera(zero_focal, Rigid3d()), std::invalid_argument);
  PinholeCamera nan_centre = TestPinhole();
  nan_centre.cx = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(RayCastCamera(nan_centre, Rigid3d()), std::invalid_argument);
  PinholeCamera empty = TestPinhole();
  empty.width = 0;
  EXPECT_THROW(RayCastCamera(empty, Rigid3d()), std::invalid_argument);
  HypersimCamera singular;
  singular.width = 64;
  singular.height = 48;
  singular.cam_from_uv << 0.5, 0.0, 0.0, 0.0, 0.4, 0.0, 0.5, 0.0,
      0.0;  // rank 2
  EXPECT_THROW(RayCastCamera(singular, Rigid3d()), std::invalid_argument);
  Rigid3d reflection;
  reflection.rotation = Vector3d(1.0, 1.0, -1.0).asDiagonal();
  EXPECT_THROW(RayCastCamera(TestPinhole(), reflection), std::invalid_argument);
  StereoRig rig;
  rig.camera = TestPinhole();
  rig.baseline = -0.1;
  EXPECT_THROW(
      StereoDisparity(FrontoPlaneScene(5.0), rig, StereoReference::kLeft),
      std::invalid_argument);
}

}  // namespace
}  // namespace panconvert
