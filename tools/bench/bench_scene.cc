#include "tools/bench/bench_scene.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace panconvert::bench {
namespace {

// Geometry in camera 0's frame.
const Vector3d kPlaneNormal(-0.15, 0.25, 1.0);  // n . X = kPlaneOffset
constexpr double kPlaneOffset = 6.0;
const Vector3d kSphereCentre(0.4, 0.2, 3.5);
constexpr double kSphereRadius = 0.8;

// Smallest s > 0 with origin + s * dir on the plane or the sphere; +inf when
// the ray hits neither.
double CastRay(const Vector3d& origin, const Vector3d& dir) {
  double best = std::numeric_limits<double>::infinity();
  const double denom = kPlaneNormal.dot(dir);
  if (denom != 0.0) {
    const double s = (kPlaneOffset - kPlaneNormal.dot(origin)) / denom;
    if (s > 0.0) best = s;
  }
  // |origin + s dir - c|^2 = r^2.
  const Vector3d oc = origin - kSphereCentre;
  const double a = dir.squaredNorm();
  const double b = oc.dot(dir);
  const double c = oc.squaredNorm() - kSphereRadius * kSphereRadius;
  const double disc = b * b - a * c;
  if (disc >= 0.0) {
    const double s = (-b - std::sqrt(disc)) / a;
    if (s > 0.0) best = std::min(best, s);
  }
  return best;
}

// Planar depth map of the scene seen by `camera` with pose cam_from_scene.
cv::Mat RenderDepth(const PinholeCamera& camera,
                    const Rigid3d& cam_from_scene) {
  const Rigid3d scene_from_cam = cam_from_scene.Inverse();
  const Matrix3d ray_from_pixel = RayFromPixelMatrix(camera);
  cv::Mat depth(camera.height, camera.width, CV_32FC1);
  for (int y = 0; y < camera.height; ++y) {
    float* row = depth.ptr<float>(y);
    for (int x = 0; x < camera.width; ++x) {
      const Vector3d ray = ray_from_pixel * Vector3d(x, y, 1.0);  // z = 1
      const double s =
          CastRay(scene_from_cam.translation, scene_from_cam.rotation * ray);
      // Planar depth of the hit point origin + s R ray is s * ray.z = s.
      row[x] = std::isfinite(s) ? static_cast<float>(s * ray.z()) : 0.0f;
    }
  }
  return depth;
}

}  // namespace

BenchScene MakeBenchScene(int width, int height) {
  if (width < 128 || height < 96) {
    throw std::invalid_argument("benchmark scene must be at least 128x96");
  }
  BenchScene scene;
  // fx scales with the width: the field of view stays 60 degrees.
  const double focal = 886.8 * width / 1024.0;
  scene.camera0 = PinholeCamera{
      width, height, focal, focal, (width - 1) / 2.0, (height - 1) / 2.0};
  scene.camera1 = scene.camera0;
  const Eigen::AngleAxisd yaw(4.0 * M_PI / 180.0, Vector3d::UnitY());
  const Eigen::AngleAxisd pitch(-1.5 * M_PI / 180.0, Vector3d::UnitX());
  const Eigen::AngleAxisd roll(1.0 * M_PI / 180.0, Vector3d::UnitZ());
  scene.cam1_from_cam0.rotation = (roll * pitch * yaw).toRotationMatrix();
  scene.cam1_from_cam0.translation = Vector3d(-0.30, 0.05, -0.10);
  scene.depth0 = RenderDepth(scene.camera0, Rigid3d());
  scene.depth1 = RenderDepth(scene.camera1, scene.cam1_from_cam0);
  // Missing depth: a block in depth0, scattered NaNs in depth1.
  const int bx = std::min(700 * width / 1024, width - 64);
  const int by = std::min(100 * height / 768, height - 48);
  scene.depth0(cv::Rect(bx, by, 64, 48)).setTo(0.0f);
  for (int i = 0; i < 2000; ++i) {
    const int x = (i * 7919) % width;
    const int y = (i * 104729) % height;
    scene.depth1.at<float>(y, x) = std::numeric_limits<float>::quiet_NaN();
  }

  // The synth Hypersim scenes' lens (readers/hypersim.cc writes the same
  // kind of M_cam_from_uv: a shifted, slightly tilted projective camera).
  scene.hypersim_camera.width = width;
  scene.hypersim_camera.height = height;
  scene.hypersim_camera.cam_from_uv << 0.5773502691896257, 0.0, -0.06, 0.0,
      0.4330127018922193, 0.09, 0.0, 0.004, -1.004;
  scene.distance.create(height, width, CV_32FC1);
  for (int y = 0; y < height; ++y) {
    const float* z = scene.depth0.ptr<float>(y);
    float* r = scene.distance.ptr<float>(y);
    for (int x = 0; x < width; ++x) {
      // Any positive field will do; keep the scene's depth structure.
      r[x] = z[x] > 0.0f ? z[x] * 1.05f : 7.5f;
    }
  }

  scene.disparity.create(height, width, CV_32FC1);
  for (int y = 0; y < height; ++y) {
    const float* z = scene.depth0.ptr<float>(y);
    float* d = scene.disparity.ptr<float>(y);
    for (int x = 0; x < width; ++x) {
      d[x] = z[x] > 0.0f ? static_cast<float>(focal * scene.baseline / z[x])
                         : 0.0f;
    }
  }

  // A texture with detail at every scale (warping cost does not depend on
  // it, but the agreement check should compare non-constant values).
  scene.image1.create(height, width, CV_8UC3);
  for (int y = 0; y < height; ++y) {
    cv::Vec3b* row = scene.image1.ptr<cv::Vec3b>(y);
    for (int x = 0; x < width; ++x) {
      const uint32_t h = (static_cast<uint32_t>(x) * 73856093u) ^
                         (static_cast<uint32_t>(y) * 19349663u);
      row[x] = cv::Vec3b(static_cast<uint8_t>((x * 3 + y) & 0xff),
                         static_cast<uint8_t>((h >> 7) & 0xff),
                         static_cast<uint8_t>((x ^ y) & 0xff));
    }
  }
  return scene;
}

}  // namespace panconvert::bench
