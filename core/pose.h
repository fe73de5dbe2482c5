#pragma once

// Rigid poses and the native pose conventions of the datasets.
//
// Inside the library a pose is always `cam_from_world` in OpenCV camera axes
// (x right, y down, z forward): X_cam = R X_world + t. Readers convert each
// dataset's native convention once, through the named functions below, each
// with a hand-worked test (core/pose_test.cc). The world frame itself is left
// as the dataset defines it: relative poses cam1_from_cam0 do not depend on it.

#include "core/types.h"

#include <Eigen/Geometry>

namespace panconvert {

// X_target = rotation * X_source + translation; name instances
// `target_from_source` (cam_from_world, cam1_from_cam0).
struct Rigid3d {
  Matrix3d rotation = Matrix3d::Identity();
  Vector3d translation = Vector3d::Zero();

  Vector3d operator*(const Vector3d& point) const {
    return rotation * point + translation;
  }
  // (a_from_b * b_from_c) = a_from_c.
  Rigid3d operator*(const Rigid3d& other) const {
    return {rotation * other.rotation,
            rotation * other.translation + translation};
  }
  Rigid3d Inverse() const;
  Matrix4d ToMatrix() const;
  // Throws std::invalid_argument unless the last row is (0, 0, 0, 1) and the
  // rotation block is orthonormal with determinant +1 (to 1e-6).
  static Rigid3d FromMatrix(const Matrix4d& matrix);
};

// Throws std::invalid_argument unless `rotation` is a proper rotation (to tol).
void CheckRotation(const Matrix3d& rotation, double tolerance = 1e-6);

// cam1_from_cam0 = cam1_from_world * world_from_cam0.
Rigid3d RelativePose(const Rigid3d& cam1_from_world,
                     const Rigid3d& cam0_from_world);

// Camera axis conventions of native poses.
enum class CameraAxes {
  kOpenCV,     // x right, y down, z forward (COLMAP, MegaDepth, KITTI, Sintel)
  kOpenGL,     // x right, y up, z backward (Blender, Hypersim, Kubric)
  kNED,        // x forward, y right, z down (TartanAir)
  kPyTorch3D,  // x left, y up, z forward (Dynamic Replica)
};

// Which way a native pose maps.
enum class PoseDirection {
  kCamFromWorld,  // world-to-camera, "extrinsics" (w2c)
  kWorldFromCam,  // camera-to-world, "camera pose" (c2w); t = camera centre
};

// S with X_opencv = S * X_native for camera coordinates in `axes`.
Matrix3d OpenCVFromCameraAxes(CameraAxes axes);

// Converts a native pose (direction + camera axes) to cam_from_world in
// OpenCV axes, keeping the native world frame.
Rigid3d CamFromWorldFromNative(const Rigid3d& native_pose,
                               PoseDirection direction,
                               CameraAxes axes);

// PyTorch3D cameras use row vectors: X_view = X_world * R + T, view axes
// x left, y up, z forward (pytorch3d/renderer/cameras.py). Returns
// cam_from_world in OpenCV axes.
Rigid3d CamFromWorldFromPyTorch3D(const Matrix3d& R, const Vector3d& T);

// Order of stored quaternion coefficients.
enum class QuaternionOrder {
  kWXYZ,  // scalar first: COLMAP images.txt, Eigen's constructor
  kXYZW,  // scalar last: TartanAir, ROS, scipy
};

// Unit quaternion from four stored coefficients. Throws std::invalid_argument
// when a coefficient is not finite or the norm is far from 1 (|n - 1| > 1e-3:
// a wrong order or a corrupt file rather than rounding).
Eigen::Quaterniond QuaternionFromCoefficients(const Vector4d& coefficients,
                                              QuaternionOrder order);

}  // namespace panconvert
