#pragma once

// The row kernels of DepthPoseToFlow (core/depth_flow.h): the projection of
// one row of depth0 into camera 1, its flow, validity and status codes, in
// a portable scalar version and AVX2 / AVX-512 twins that give identical
// bytes. DepthPoseToFlow computes the per-row coefficients and runs the
// kernel SelectRowKernel picks on every row, at the kernel level
// (core/depth_flow_levels.h) it was given.

#include <cstdint>

namespace panconvert {
namespace depth_flow_rows {

// Coefficients of one row: every quantity q is linear along a row,
// q(x) = q0 + x * q1 (the ray of camera 0, R ray, and B R ray with B the
// pixel-from-ray matrix of camera 1), plus the constants of the pose, the
// in-view bounds of img1 and the target depth map of the occlusion test.
struct RowCoefficients {
  double ray0[3], ray1[3];      // ray of camera 0 (OpenCV frame)
  double point0[3], point1[3];  // R ray
  double pixel0[3], pixel1[3];  // B R ray
  double t[3];                  // translation of cam1_from_cam0
  double b[3];                  // B t
  double x_max, y_max;          // in-view bounds of img1
  double y;                     // the row
  const float* depth1;          // target depth map (occlusion test only)
  int depth1_step;              // in floats
  int width1, height1;
  float threshold;  // occlusion_threshold (float32, as the depth maps)
};

// What the row kernels compute the target position from. kPinholePlanar is
// kPlanar where ray0.z == 1 at every pixel (a pinhole camera 0) and the z rows
// of R ray0 and B R ray0 and of t and B t are the same (a pinhole camera 1):
// then scale == 1 and n.z == nh.z exactly, and the kernel skips those
// products without changing a bit of the result.
enum class Geometry { kPinholePlanar, kPlanar, kDistance };

// One row: width pixels of depth0 into flow (2 floats a pixel), valid and
// status, with the kernel of `level` (0 scalar, 1 AVX2, 2 AVX-512; at most
// internal::WidestDepthFlowKernelLevel()).
using RowKernel = void (*)(const float* depth,
                           int width,
                           const RowCoefficients& c,
                           int level,
                           float* flow,
                           uint8_t* valid,
                           uint8_t* status);

// The row kernel of a geometry, with or without the occlusion test.
RowKernel SelectRowKernel(Geometry geometry, bool occlusion_test);

}  // namespace depth_flow_rows
}  // namespace panconvert
