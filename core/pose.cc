#include "core/pose.h"

#include "core/check.h"

#include <cmath>

namespace panconvert {

Rigid3d Rigid3d::Inverse() const {
  const Matrix3d rt = rotation.transpose();
  return {rt, -(rt * translation)};
}

Matrix4d Rigid3d::ToMatrix() const {
  Matrix4d m = Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = rotation;
  m.topRightCorner<3, 1>() = translation;
  return m;
}

Rigid3d Rigid3d::FromMatrix(const Matrix4d& matrix) {
  PANCONVERT_CHECK_MSG(matrix.allFinite(), "pose matrix is not finite");
  PANCONVERT_CHECK_MSG(
      matrix.row(3).isApprox(Eigen::RowVector4d(0, 0, 0, 1)),
      "pose matrix last row must be (0 0 0 1), got " << matrix.row(3));
  Rigid3d pose{matrix.topLeftCorner<3, 3>(), matrix.topRightCorner<3, 1>()};
  CheckRotation(pose.rotation);
  return pose;
}

void CheckRotation(const Matrix3d& rotation, double tolerance) {
  PANCONVERT_CHECK_MSG(rotation.allFinite(), "rotation is not finite");
  const double orthogonality =
      (rotation.transpose() * rotation - Matrix3d::Identity())
          .cwiseAbs()
          .maxCoeff();
  PANCONVERT_CHECK_MSG(orthogonality <= tolerance,
                       "rotation is not orthonormal (max |R^T R - I| = "
                           << orthogonality << ")");
  PANCONVERT_CHECK_MSG(rotation.determinant() > 0.0,
                       "rotation has determinant " << rotation.determinant()
                                                   << " (a reflection)");
}

Rigid3d RelativePose(const Rigid3d& cam1_from_world,
                     const Rigid3d& cam0_from_world) {
  return cam1_from_world * cam0_from_world.Inverse();
}

Matrix3d OpenCVFromCameraAxes(CameraAxes axes) {
  Matrix3d s;
  switch (axes) {
    case CameraAxes::kOpenCV:
      return Matrix3d::Identity();
    case CameraAxes::kOpenGL:
      return Vector3d(1.0, -1.0, -1.0).asDiagonal();
    case CameraAxes::kNED:
      // OpenCV x (right) = NED y, OpenCV y (down) = NED z, OpenCV z = NED x.
      s << 0, 1, 0, 0, 0, 1, 1, 0, 0;
      return s;
    case CameraAxes::kPyTorch3D:
      return Vector3d(-1.0, -1.0, 1.0).asDiagonal();
  }
  PANCONVERT_CHECK_MSG(false, "unknown CameraAxes " << static_cast<int>(axes));
}

Rigid3d CamFromWorldFromNative(const Rigid3d& native_pose,
                               PoseDirection direction,
                               CameraAxes axes) {
  CheckRotation(native_pose.rotation);
  const Rigid3d native_cam_from_world =
      direction == PoseDirection::kCamFromWorld ? native_pose
                                                : native_pose.Inverse();
  // X_cv = S X_native_cam = S (R X_w + t).
  const Matrix3d s = OpenCVFromCameraAxes(axes);
  return {s * native_cam_from_world.rotation,
          s * native_cam_from_world.translation};
}

Rigid3d CamFromWorldFromPyTorch3D(const Matrix3d& R, const Vector3d& T) {
  // Row vectors: X_view^T = X_world^T R + T^T, i.e. X_view = R^T X_world + T.
  return CamFromWorldFromNative(
      {R.transpose(), T}, PoseDirection::kCamFromWorld, CameraAxes::kPyTorch3D);
}

Eigen::Quaterniond QuaternionFromCoefficients(const Vector4d& coefficients,
                                              QuaternionOrder order) {
  PANCONVERT_CHECK_MSG(
      coefficients.allFinite(),
      "quaternion coefficients are not finite: " << coefficients.transpose());
  const double norm = coefficients.norm();
  PANCONVERT_CHECK_MSG(std::abs(norm - 1.0) <= 1e-3,
                       "quaternion norm " << norm << " is not 1 (coefficients "
                                          << coefficients.transpose() << ")");
  Eigen::Quaterniond q = order == QuaternionOrder::kWXYZ
                             ? Eigen::Quaterniond(coefficients[0],
                                                  coefficients[1],
                                                  coefficients[2],
                                                  coefficients[3])
                             : Eigen::Quaterniond(coefficients[3],
                                                  coefficients[0],
                                                  coefficients[1],
                                                  coefficients[2]);
  q.normalize();
  return q;
}

}  // namespace panconvert
