#pragma once

// Shared pieces of the geometry exactness tests (geometry_exactness_*_test.cc):
// the tolerances of DESIGN.md §7, the two camera models with no symmetry to
// hide a bug, and the posed cases camera 1 takes around camera 0, so the
// depth + pose -> flow tests and the flow -> depth tests measure the same
// cameras and motions.
//
// The tests check core's geometric conversions against the independent ray
// caster (synth/ray_caster.h), which derives rays and projections from
// the camera parameters by its own route (Cramer's rule on the world-frame ray
// function, never K X / z or core's matrices).
//
// Bars (issue text, DESIGN.md §7):
//  - Flow: on pixels valid in both, max |core - truth| <= 1e-4 px. "truth" is
//    the ray caster's flow from the values actually stored (the float32 depth
//    map fed through ProjectDepthMap): that is the §7 "ground truth from the
//    values actually stored" bar, which checks the conversion and not the
//    storage. Each test also checks the exact geometry (the double-precision
//    hit point) within the propagated float32 bound: float32 rounding moves
//    a depth by at most 2^-24 of its value, so per pixel the stored-value
//    truth may differ from the exact flow by the flow change under a 2^-24
//    relative depth change (computed, not assumed); here that is < 3e-5 px,
//    so core also meets 1e-4 px against the exact geometry.
//  - Validity: status maps agree on >= 99.5 % of pixels, and every
//    disagreement lies at a depth discontinuity (core's occlusion test looks
//    at the 4 target pixels around p1, the ray caster casts a ray).
//  - Round trips (flow -> depth -> flow, disparity -> flow -> disparity) are
//    exact to float precision.
// Every comparison asserts that a substantial number of pixels was compared.

#include "core/camera.h"
#include "core/pose.h"
#include "synth/ray_caster.h"

#include <Eigen/Geometry>

#include <vector>

namespace panconvert::testing {

inline constexpr double kFlowTolerancePx = 1e-4;
inline constexpr double kFloatEps = 1.0 / (1 << 23);  // float32 machine epsilon

inline PinholeCamera TestPinhole(int width = 160, int height = 120) {
  // Off-centre principal point and fx != fy so no symmetry hides a bug.
  return PinholeCamera{width,
                       height,
                       0.95 * width,
                       0.93 * width,
                       0.5 * (width - 1) + 1.8,
                       0.5 * (height - 1) - 0.9};
}

// A Hypersim tilt-shift camera: third row of M is not (0, 0, -1), and the
// first two rows carry off-centre (shift) terms.
inline HypersimCamera TiltShiftCamera(int width = 160, int height = 120) {
  HypersimCamera camera;
  camera.width = width;
  camera.height = height;
  camera.cam_from_uv << 0.58, 0.015, -0.06,  //
      0.0, 0.435, 0.08,                      //
      0.05, -0.1, -1.0;
  return camera;
}

inline Rigid3d Cam1FromCam0(const Rigid3d& cam1_from_world,
                            const Rigid3d& cam0_from_world) {
  // Written out rather than through core's RelativePose.
  const Matrix3d r =
      cam1_from_world.rotation * cam0_from_world.rotation.transpose();
  return {r, cam1_from_world.translation - r * cam0_from_world.translation};
}

inline const Vector3d kEye0(0.0, -3.0, -1.5);
inline const Vector3d kTarget(0.0, 0.0, 2.0);

struct PoseCase {
  const char* name;
  Rigid3d cam1_from_world;
  int min_valid_percent;  // pixels valid in both, lower bound
};

// Camera 0 is LookAt(kEye0, kTarget) for every case.
inline std::vector<PoseCase> PoseCases() {
  const Vector3d forward_dir = (kTarget - kEye0).normalized();
  // A roll of camera 1 about its optical axis on top of the look-at.
  const Rigid3d rolled = [&] {
    Rigid3d pose = LookAt(Vector3d(0.3, -2.8, -1.35), Vector3d(0.2, 0.1, 2.1));
    const Matrix3d roll =
        Eigen::AngleAxisd(0.12, Vector3d::UnitZ()).toRotationMatrix();
    return Rigid3d{roll * pose.rotation, roll * pose.translation};
  }();
  return {
      {"rotation_translation", rolled, 60},
      {"forward_motion", LookAt(kEye0 + 0.8 * forward_dir, kTarget), 50},
      {"large_baseline",
       LookAt(Vector3d(1.7, -2.5, -0.8), Vector3d(0.2, 0.0, 2.0)),
       35},
      {"pure_rotation", LookAt(kEye0, Vector3d(0.4, 0.2, 2.0)), 60},
  };
}

}  // namespace panconvert::testing
