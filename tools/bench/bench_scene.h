#pragma once

// The deterministic inputs of the kernel benchmarks (docs/benchmarks.md): an
// analytic scene at 1024x768 seen by two pinhole cameras, and the inputs of
// the other kernels derived from it.
//
// The scene, in camera 0's frame (OpenCV axes, metres): a slanted plane
// n . X = d behind a sphere, seen with fx = fy = 886.8 (Hypersim's 60 degree
// field of view at 1024 px) and a relative pose of a few degrees and ~0.3 m.
// depth0 / depth1 are the exact ray-cast planar depths (float32); a 64x48
// block of depth0 is missing (0) and 2000 pixels of depth1 are NaN.

#include "core/camera.h"
#include "core/pose.h"

#include <opencv2/core.hpp>

namespace panconvert::bench {

struct BenchScene {
  PinholeCamera camera0;
  PinholeCamera camera1;
  Rigid3d cam1_from_cam0;
  double occlusion_threshold = 0.01;
  cv::Mat depth0;  // CV_32FC1 planar depth of camera 0
  cv::Mat depth1;  // CV_32FC1 planar depth of camera 1
  // Hypersim's projective camera (the synth scenes' M_cam_from_uv, a shifted
  // and slightly tilted lens) and a Euclidean distance map for it.
  HypersimCamera hypersim_camera;
  cv::Mat distance;  // CV_32FC1, > 0
  // Left-reference disparity fx * baseline / depth0 (0 where depth0 is 0).
  double baseline = 0.12;
  cv::Mat disparity;  // CV_32FC1
  // An 8-bit 3-channel textured image of camera 1's size, to warp.
  cv::Mat image1;  // CV_8UC3
};

// width x height must be at least 128 x 96 (the missing block must fit).
BenchScene MakeBenchScene(int width = 1024, int height = 768);

}  // namespace panconvert::bench
