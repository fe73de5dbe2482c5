#pragma once

// Posed depth <-> flow, written through the camera model (DESIGN.md §2,
// PanMatch eq. 4-7).
//
// DepthPoseToFlow: X0 = Unproject(cam0, p0, depth0(p0)); X1 = cam1_from_cam0
// X0; p1 = Project(cam1, X1); F = p1 - p0. A pixel is invalid when depth0 is
// not finite or <= 0, X1 is not in front of camera 1, p1 is out of view, or the
// target depth map disagrees (occlusion).
//
// FlowPoseToDepth: per pixel least squares over the two linear equations that
// the u and v reprojection constraints give for the depth z of p0 (paper
// eq. 5-7): with g = H p0 / (A0 p0).z, H = B1 R A0 (A0 = cam0's ray matrix,
// B1 = cam1's pixel-from-ray matrix, so H = K1 R K0^-1 for pinholes) and
// b = B1 t, the equations are z (x1 g_z - g_x) = b_x - x1 b_z and
// z (y1 g_z - g_y) = b_y - y1 b_z, so z = (A_u b_u + A_v b_v) / (A_u^2 +
// A_v^2).

#include "core/camera.h"
#include "core/pose.h"
#include "core/types.h"

#include <cstdint>

namespace panconvert {

// Why a pixel has no correspondence (CV_8UC1 status map values).
enum class CorrespondenceStatus : uint8_t {
  kValid = 0,
  kNoDepth = 1,       // depth0 not finite or <= 0
  kBehindTarget = 2,  // X1 not in front of camera 1
  kOutOfView = 3,     // p1 outside img1 (in-view rule of DESIGN.md §2)
  kOccluded = 4,  // target depth disagrees, or no valid target depth near p1
};

struct DepthToFlowOptions {
  // Relative depth tolerance of the occlusion test |z1_map - z1| / z1_map.
  // 0.01 suits rendered depth; use 0.05 for multi-view stereo depth
  // (MegaDepth).
  double occlusion_threshold = 0.01;
};

struct DepthToFlowResult {
  FlowField flow;  // flow (0, 0) and valid 0 wherever status != kValid
  cv::Mat status;  // CV_8UC1 of CorrespondenceStatus
};

// depth0: img0-sized depth (CV_32F, CV_64F or CV_16F) of kind `kind`.
// depth1: optional target depth map of the same kind, img1-sized; when empty
// (cv::Mat()) the occlusion test is skipped. Among the up to four pixels of
// img1 around p1 that have valid depth, the one closest to the predicted value
// (z1 for kPlanarZ, |X1| for kRayDistance) decides: occluded when
// |map - predicted| / map > occlusion_threshold.
// Throws std::invalid_argument on size mismatches or bad cameras.
DepthToFlowResult DepthPoseToFlow(const Camera& camera0,
                                  const cv::Mat& depth0,
                                  const Camera& camera1,
                                  const Rigid3d& cam1_from_cam0,
                                  DepthKind kind,
                                  const cv::Mat& depth1 = cv::Mat(),
                                  const DepthToFlowOptions& options = {});

// Per-pixel planar depth z from Euclidean ray distance r (CV_32FC1 out):
// z = r * ray.z / |ray| with the true ray of each pixel centre.
cv::Mat DistanceToPlanarDepth(const Camera& camera, const cv::Mat& distance);

struct FlowToDepthOptions {
  // Keep a pixel when A_u^2 + A_v^2 > min_parallax_factor * fx of camera 0
  // (the gate of the public PanMatch code, peers.md).
  double min_parallax_factor = 0.4;
};

struct FlowToDepthResult {
  cv::Mat depth;  // CV_32FC1 planar depth in camera 0, 0 where invalid
  cv::Mat valid;  // CV_8UC1, 255 valid
};

// flow: CV_32FC2 from img0 to img1; valid: optional CV_8UC1 mask of the flow
// (empty = all valid). Invalid where the flow is invalid, the system is
// degenerate (see options), or z is not finite and > 0.
FlowToDepthResult FlowPoseToDepth(const cv::Mat& flow,
                                  const cv::Mat& valid,
                                  const Camera& camera0,
                                  const Camera& camera1,
                                  const Rigid3d& cam1_from_cam0,
                                  const FlowToDepthOptions& options = {});

}  // namespace panconvert
