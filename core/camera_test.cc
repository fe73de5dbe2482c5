#include "core/camera.h"

#include <gtest/gtest.h>

#include <cmath>

namespace panconvert {
namespace {

PinholeCamera ExamplePinhole() {
  return {640, 480, 500.0, 510.0, 319.5, 239.5};
}

// Hypersim's standard camera: horizontal FOV 60 degrees, 1024x768.
HypersimCamera StandardHypersim() {
  HypersimCamera camera;
  const double tan_x = std::tan(M_PI / 6.0);
  camera.cam_from_uv =
      Vector3d(tan_x, tan_x * 768.0 / 1024.0, -1.0).asDiagonal();
  return camera;
}

// Tilt-shift: third row not (0, 0, -1), off-centre terms.
HypersimCamera TiltShiftHypersim() {
  HypersimCamera camera;
  camera.cam_from_uv << 0.58, 0.01, 0.05, -0.02, 0.43, -0.21, 0.04, -0.08, -1.0;
  return camera;
}

// The same battery for every model (COLMAP's TestModel pattern).
void TestModel(const Camera& camera) {
  SCOPED_TRACE(std::string(CameraModelName(ModelId(camera))));
  EXPECT_NO_THROW(CheckCamera(camera));
  EXPECT_EQ(CameraModelFromName(CameraModelName(ModelId(camera))),
            ModelId(camera));
  const Matrix3d a = RayFromPixelMatrix(camera);
  const Matrix3d b = PixelFromRayMatrix(camera);
  EXPECT_LT((a * b - Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  for (double y : {0.0, 10.25, Height(camera) - 1.0}) {
    for (double x : {0.0, 3.5, Width(camera) - 1.0}) {
      const Vector2d pixel(x, y);
      const Vector3d ray = PixelToRay(camera, pixel);
      EXPECT_GT(ray.z(), 0.0) << "rays through the image look forward";
      for (double depth : {0.5, 7.0, 1234.0}) {
        for (DepthKind kind : {DepthKind::kPlanarZ, DepthKind::kRayDistance}) {
          const Vector3d point = Unproject(camera, pixel, depth, kind);
          const double measured =
              kind == DepthKind::kPlanarZ ? point.z() : point.norm();
          EXPECT_NEAR(measured, depth, 1e-12 * depth);
          const auto projected = Project(camera, point);
          ASSERT_TRUE(projected.has_value());
          EXPECT_LT((*projected - pixel).norm(), 1e-9);
        }
      }
      EXPECT_FALSE(Project(camera, -ray).has_value()) << "behind the camera";
    }
  }
}

TEST(PinholeCamera, Nominal) { TestModel(ExamplePinhole()); }
TEST(HypersimCamera, Standard) { TestModel(StandardHypersim()); }
TEST(HypersimCamera, TiltShift) { TestModel(TiltShiftHypersim()); }

TEST(PinholeCamera, ProjectsWithK) {
  const PinholeCamera camera = ExamplePinhole();
  const auto p = Project(camera, Vector3d(1.0, -2.0, 4.0));
  ASSERT_TRUE(p.has_value());
  EXPECT_DOUBLE_EQ(p->x(), 500.0 * 0.25 + 319.5);
  EXPECT_DOUBLE_EQ(p->y(), 510.0 * -0.5 + 239.5);
  EXPECT_DOUBLE_EQ(FocalLengthX(camera), 500.0);
}

TEST(HypersimCamera, StandardSceneIsCentredPinhole) {
  // fx = fy = (W / 2) / tan(30 deg) ~ 886.81 px, principal point at the
  // image centre (511.5, 383.5) in the integer-centre convention.
  const double f = 512.0 / std::tan(M_PI / 6.0);
  const PinholeCamera pinhole{1024, 768, f, f, 511.5, 383.5};
  const Matrix3d a = RayFromPixelMatrix(StandardHypersim());
  const Matrix3d b = RayFromPixelMatrix(pinhole);
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-12);
  // 512 / tan(30 deg) = 886.8100134752...
  EXPECT_NEAR(FocalLengthX(StandardHypersim()), 886.81001347526, 1e-9);
}

TEST(HypersimCamera, PixelCentreMapping) {
  // Centre of pixel (0, 0) is (u, v) = (1/W - 1, 1 - 1/H): with M = I the
  // Hypersim-frame ray is (u, v, 1), i.e. OpenCV (u, -v, -1).
  HypersimCamera camera;
  camera.width = 4;
  camera.height = 2;
  const Vector3d ray = PixelToRay(camera, Vector2d(0.0, 0.0));
  EXPECT_DOUBLE_EQ(ray.x(), 0.25 - 1.0);
  EXPECT_DOUBLE_EQ(ray.y(), -(1.0 - 0.5));
  EXPECT_DOUBLE_EQ(ray.z(), -1.0);
}

TEST(Camera, RejectsBadParameters) {
  EXPECT_THROW(CheckCamera(PinholeCamera{0, 480, 500, 500, 0, 0}),
               std::invalid_argument);
  EXPECT_THROW(CheckCamera(PinholeCamera{640, -1, 500, 500, 0, 0}),
               std::invalid_argument);
  EXPECT_THROW(CheckCamera(PinholeCamera{640, 480, 0, 500, 0, 0}),
               std::invalid_argument);
  EXPECT_THROW(CheckCamera(PinholeCamera{640, 480, NAN, 500, 0, 0}),
               std::invalid_argument);
  HypersimCamera singular;
  singular.cam_from_uv.setZero();
  EXPECT_THROW(CheckCamera(singular), std::invalid_argument);
  Matrix3d skewed = ExamplePinhole().K();
  skewed(0, 1) = 0.1;
  EXPECT_THROW(PinholeCamera::FromK(skewed, 640, 480), std::invalid_argument);
  EXPECT_THROW(CameraModelFromName("fisheye"), std::invalid_argument);
}

TEST(PixelCentre, ColmapHalfPixel) {
  EXPECT_EQ(ToIntegerCentre(Vector2d(0.5, 0.5), PixelCentre::kHalf),
            Vector2d(0.0, 0.0));
  EXPECT_EQ(ToIntegerCentre(Vector2d(3.0, 4.0), PixelCentre::kInteger),
            Vector2d(3.0, 4.0));
  const PinholeCamera camera = PinholeFromConvention(
      500.0, 500.0, 320.0, 240.0, 640, 480, PixelCentre::kHalf);
  EXPECT_DOUBLE_EQ(camera.cx, 319.5);
  EXPECT_DOUBLE_EQ(camera.cy, 239.5);
}

TEST(InView, BorderRule) {
  EXPECT_TRUE(InView(10, 5, 0.0, 0.0));
  EXPECT_TRUE(InView(10, 5, 9.0, 4.0));
  EXPECT_FALSE(InView(10, 5, 10.0 - 0.7, 2.0));
  EXPECT_FALSE(InView(10, 5, -1e-9, 2.0));
  EXPECT_FALSE(InView(10, 5, NAN, 2.0));
}

}  // namespace
}  // namespace panconvert
