#include "core/pose.h"

#include <gtest/gtest.h>

#include <cmath>

namespace panconvert {
namespace {

constexpr double kTol = 1e-12;

Matrix3d RotationZ(double angle) {
  return Eigen::AngleAxisd(angle, Vector3d::UnitZ()).toRotationMatrix();
}

void ExpectNear(const Vector3d& actual, const Vector3d& expected) {
  EXPECT_LT((actual - expected).norm(), kTol)
      << "actual " << actual.transpose() << " expected "
      << expected.transpose();
}

TEST(Rigid3d, ComposeAndInverse) {
  const Rigid3d a{RotationZ(0.3), Vector3d(1, 2, 3)};
  const Rigid3d b{Eigen::AngleAxisd(-0.7, Vector3d(1, 1, 0).normalized())
                      .toRotationMatrix(),
                  Vector3d(-4, 0.5, 2)};
  const Vector3d p(0.1, -0.2, 5.0);
  ExpectNear((a * b) * p, a * (b * p));
  ExpectNear(a.Inverse() * (a * p), p);
  EXPECT_LT((Rigid3d::FromMatrix(a.ToMatrix()).ToMatrix() - a.ToMatrix())
                .cwiseAbs()
                .maxCoeff(),
            kTol);
}

TEST(Rigid3d, FromMatrixRejectsNonRigid) {
  Matrix4d m = Matrix4d::Identity();
  m(0, 0) = 2.0;
  EXPECT_THROW(Rigid3d::FromMatrix(m), std::invalid_argument);
  m = Matrix4d::Identity();
  m(0, 0) = -1.0;  // reflection
  EXPECT_THROW(Rigid3d::FromMatrix(m), std::invalid_argument);
  m = Matrix4d::Identity();
  m(3, 0) = 1.0;
  EXPECT_THROW(Rigid3d::FromMatrix(m), std::invalid_argument);
  m = Matrix4d::Identity();
  m(1, 3) = NAN;
  EXPECT_THROW(Rigid3d::FromMatrix(m), std::invalid_argument);
}

TEST(RelativePose, StereoBaseline) {
  // Camera 1 sits 1 m to the right of camera 0 (centre (1, 0, 0)).
  const Rigid3d cam0_from_world;
  const Rigid3d cam1_from_world{Matrix3d::Identity(), Vector3d(-1, 0, 0)};
  const Rigid3d cam1_from_cam0 = RelativePose(cam1_from_world, cam0_from_world);
  ExpectNear(cam1_from_cam0 * Vector3d(0, 0, 5), Vector3d(-1, 0, 5));
}

TEST(CamFromWorldFromNative, OpenGLCameraToWorld) {
  // Hypersim / Blender: camera at C = (1, 2, 3), axes aligned with the world,
  // looking along -z with +y up. A point 5 m ahead and 1 m up is at OpenCV
  // (0, -1, 5).
  const Rigid3d world_from_cam{Matrix3d::Identity(), Vector3d(1, 2, 3)};
  const Rigid3d cam_from_world = CamFromWorldFromNative(
      world_from_cam, PoseDirection::kWorldFromCam, CameraAxes::kOpenGL);
  ExpectNear(cam_from_world * Vector3d(1, 3, -2), Vector3d(0, -1, 5));
  ExpectNear(cam_from_world * Vector3d(1, 2, 3), Vector3d(0, 0, 0));
}

TEST(CamFromWorldFromNative, OpenGLRotatedCamera) {
  // Camera turned 90 degrees to the left about the world up axis (+y): it
  // now looks along world -x. A point at world (-4, 0, 0) is 4 m ahead, and
  // world +z is to the camera's left (right = forward x up = -z).
  const Rigid3d world_from_cam{
      Eigen::AngleAxisd(M_PI / 2, Vector3d::UnitY()).toRotationMatrix(),
      Vector3d::Zero()};
  const Rigid3d cam_from_world = CamFromWorldFromNative(
      world_from_cam, PoseDirection::kWorldFromCam, CameraAxes::kOpenGL);
  ExpectNear(cam_from_world * Vector3d(-4, 0, 0), Vector3d(0, 0, 4));
  ExpectNear(cam_from_world * Vector3d(-4, 0, 1), Vector3d(-1, 0, 4));
}

TEST(CamFromWorldFromNative, TartanAirNED) {
  // TartanAir pose_left.txt: camera-to-world, NED camera axes (x forward,
  // y right, z down). Identity pose at the origin: the world point 5 ahead,
  // 1 right and 2 down is at OpenCV (1, 2, 5).
  const Rigid3d world_from_cam;
  const Rigid3d cam_from_world = CamFromWorldFromNative(
      world_from_cam, PoseDirection::kWorldFromCam, CameraAxes::kNED);
  ExpectNear(cam_from_world * Vector3d(5, 1, 2), Vector3d(1, 2, 5));
  // Camera yawed 90 degrees right (about NED z, down), at (10, 0, 0): it looks
  // along world +y (east); a point 3 m east of it is 3 m ahead, and south
  // (world -x) is to its right.
  const Rigid3d yawed{RotationZ(M_PI / 2), Vector3d(10, 0, 0)};
  const Rigid3d yawed_cam_from_world = CamFromWorldFromNative(
      yawed, PoseDirection::kWorldFromCam, CameraAxes::kNED);
  ExpectNear(yawed_cam_from_world * Vector3d(10, 3, 0), Vector3d(0, 0, 3));
  ExpectNear(yawed_cam_from_world * Vector3d(9, 3, 0), Vector3d(1, 0, 3));
}

TEST(CamFromWorldFromNative, OpenCVWorldToCameraIsIdentity) {
  const Rigid3d pose{RotationZ(0.4), Vector3d(1, -2, 3)};
  const Rigid3d converted = CamFromWorldFromNative(
      pose, PoseDirection::kCamFromWorld, CameraAxes::kOpenCV);
  EXPECT_LT((converted.ToMatrix() - pose.ToMatrix()).cwiseAbs().maxCoeff(),
            kTol);
}

TEST(CamFromWorldFromPyTorch3D, RowVectorsAndAxes) {
  // PyTorch3D: X_view = X_world R + T (row vectors), view x left, y up, z
  // forward. R = I, T = (0, 0, 3): world (1, 1, 0) -> view (1, 1, 3) ->
  // OpenCV (-1, -1, 3).
  const Rigid3d cam_from_world =
      CamFromWorldFromPyTorch3D(Matrix3d::Identity(), Vector3d(0, 0, 3));
  ExpectNear(cam_from_world * Vector3d(1, 1, 0), Vector3d(-1, -1, 3));
  // R rotates row vectors: with R = Rz(90deg) as a matrix, X_view = R^T X.
  // World (1, 0, 0) -> R^T (1, 0, 0) = (cos, -sin, 0) = (0, -1, 0) view ->
  // OpenCV (0, 1, 0).
  const Rigid3d rotated =
      CamFromWorldFromPyTorch3D(RotationZ(M_PI / 2), Vector3d::Zero());
  ExpectNear(rotated * Vector3d(1, 0, 0), Vector3d(0, 1, 0));
}

TEST(QuaternionFromCoefficients, Orders) {
  const double s = std::sqrt(0.5);
  // 90 degrees about z maps x to y.
  const auto wxyz =
      QuaternionFromCoefficients(Vector4d(s, 0, 0, s), QuaternionOrder::kWXYZ);
  const auto xyzw =
      QuaternionFromCoefficients(Vector4d(0, 0, s, s), QuaternionOrder::kXYZW);
  ExpectNear(wxyz * Vector3d::UnitX(), Vector3d::UnitY());
  ExpectNear(xyzw * Vector3d::UnitX(), Vector3d::UnitY());
  // Reading scalar-last data as scalar-first gives another rotation.
  const auto wrong =
      QuaternionFromCoefficients(Vector4d(0, 0, s, s), QuaternionOrder::kWXYZ);
  EXPECT_GT((wrong * Vector3d::UnitX() - Vector3d::UnitY()).norm(), 0.5);
}

TEST(QuaternionFromCoefficients, RejectsBadNorm) {
  EXPECT_THROW(
      QuaternionFromCoefficients(Vector4d(1, 1, 0, 0), QuaternionOrder::kWXYZ),
      std::invalid_argument);
  EXPECT_THROW(
      QuaternionFromCoefficients(Vector4d(0, 0, 0, 0), QuaternionOrder::kXYZW),
      std::invalid_argument);
  EXPECT_THROW(QuaternionFromCoefficients(Vector4d(NAN, 0, 0, 1),
                                          QuaternionOrder::kXYZW),
               std::invalid_argument);
}

TEST(OpenCVFromCameraAxes, AreProperRotations) {
  for (CameraAxes axes : {CameraAxes::kOpenCV,
                          CameraAxes::kOpenGL,
                          CameraAxes::kNED,
                          CameraAxes::kPyTorch3D}) {
    EXPECT_NO_THROW(CheckRotation(OpenCVFromCameraAxes(axes)));
  }
}

}  // namespace
}  // namespace panconvert
