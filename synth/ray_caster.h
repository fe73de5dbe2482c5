#pragma once

// An independent synthetic-scene ray caster: exact depth, Euclidean distance,
// correspondences with visibility, and rectified-stereo disparity for a scene
// of a handful of analytic primitives (planes, rectangles, boxes, spheres).
//
// Purpose: ground truth for the core conversions (core/depth_flow.h,
// core/disparity.h) and for the synthetic dataset generators. To make tests
// against core meaningful, this file derives everything from the camera
// *parameters* by its own route and never calls core's RayFromPixelMatrix,
// PixelFromRayMatrix, PixelToRay, Project, Unproject or any conversion:
//
//  - Pixel rays (world frame) come straight from the model definition:
//    pinhole: R^T ((x - cx) / fx, (y - cy) / fy, 1); Hypersim: u = (2x + 1) / W
//    - 1, v = 1 - (2y + 1) / H, d = M_cam_from_uv (u, v, 1) in Hypersim axes
//    (x right, y up, z back), OpenCV axes by diag(1, -1, -1), world by R^T.
//  - Projection of a world point X is the inverse of that ray function: the
//    ray through pixel (x, y) is affine in (x, y), d(x, y) = a + x b_x + y b_y
//    (a, b_x, b_y read off the ray function at three image corners), so
//    X - C = s d(x, y) is a 3x3 linear system in (s, s x, s y), solved by
//    Cramer's rule with world-frame vectors: x and y are ratios of
//    determinants. No K, no M^-1, no perspective division X / z.
//
// Conventions are those of DESIGN.md §2: pixel centre (row i, column j) at
// (x, y) = (j, i); OpenCV camera axes; poses cam_from_world; in view iff
// 0 <= x <= W - 1 and 0 <= y <= H - 1 (up to a 1e-9 px rounding guard, see
// CorrespondenceOptions). All geometry is double precision.
//
// No-hit convention: where a pixel's ray hits nothing, depth and distance are
// +infinity (the ray escapes), world points are NaN, the primitive id is -1
// and the image shows the scene's background colour.

#include "core/camera.h"
#include "core/depth_flow.h"
#include "core/disparity.h"
#include "core/pose.h"
#include "core/types.h"

#include <cstdint>
#include <limits>
#include <optional>
#include <variant>
#include <vector>

namespace panconvert {

// ---------------------------------------------------------------------------
// Scene description.

// Infinite plane through `point` with normal `normal` (any length > 0).
struct PlaneShape {
  Vector3d point = Vector3d::Zero();
  Vector3d normal = Vector3d::UnitZ();
};

// Finite rectangle: centre + a u + b v for a, b in [-1, 1]. half_u and
// half_v are the half-edge vectors and must be orthogonal and non-zero.
struct RectangleShape {
  Vector3d centre = Vector3d::Zero();
  Vector3d half_u = Vector3d::UnitX();
  Vector3d half_v = Vector3d::UnitY();
};

// Box |X_box| <= half_extents (per axis), X_world = world_from_box X_box.
// An axis-aligned box has an identity rotation.
struct BoxShape {
  Rigid3d world_from_box;
  Vector3d half_extents = Vector3d::Ones();
};

struct SphereShape {
  Vector3d centre = Vector3d::Zero();
  double radius = 1.0;
};

using Shape = std::variant<PlaneShape, RectangleShape, BoxShape, SphereShape>;

// Deterministic procedural solid texture, evaluated at world points (the scene
// is static, so a surface point has the same colour in every view):
//   pattern = 0.6 + checker_contrast * soft_checker(Q (X + offset) / cell)
//                 + sum_k wave_amplitude * sin(k_k . X + phase_k + channel
//                 shift)
// where soft_checker is a product of three tanh(4 sin(pi s)) factors (edges
// about a pixel wide at typical scales, never aliased to a hard step), Q is a
// generic rotation (so no axis-aligned plane is parallel to the checker
// lattice) and the wave vectors have wavelengths between about 0.1 and 0.5
// scene units in generic directions: rich enough to discriminate sub-pixel
// shifts by warping.
struct Texture {
  Vector3d colour = Vector3d(0.8, 0.8, 0.8);  // RGB base colour in [0, 1]
  double checker_cell = 0.3;                  // scene units
  double checker_contrast = 0.2;
  double wave_amplitude = 0.05;  // per wave; kNumWaves waves
  static constexpr int kNumWaves = 4;
  Matrix3d checker_rotation = Matrix3d::Identity();
  Vector3d checker_offset = Vector3d::Zero();
  Vector3d wave_vectors[kNumWaves];  // radians per scene unit
  double wave_phases[kNumWaves] = {0.0, 0.0, 0.0, 0.0};

  // A texture of the given colour whose pattern parameters are derived from
  // `seed` by a fixed integer hash (identical on every platform).
  static Texture FromSeed(const Vector3d& colour, uint64_t seed);

  // Pattern colour (RGB, [0, 1] before shading) at a world point.
  Vector3d Evaluate(const Vector3d& point) const;
};

struct Primitive {
  Shape shape;
  Texture texture;
};

struct Scene {
  std::vector<Primitive> primitives;
  // Direction towards the (directional) light, world frame; any length > 0.
  Vector3d light_direction = Vector3d(-0.3, -1.0, -0.6);
  double ambient = 0.35;  // shade = ambient + (1 - ambient) max(0, n.l)
  Vector3d background = Vector3d(0.05, 0.05, 0.08);  // RGB where no hit

  // Appends a primitive with Texture::FromSeed(colour, index) and returns its
  // id (the index in `primitives`).
  int Add(const Shape& shape, const Vector3d& colour);
};

// A small scene used by tests and synthetic generators (world frame
// OpenCV-like, y down): floor y = 0, back wall z = 4, an axis-aligned box
// standing on the floor, a posed (yawed and tipped) box hovering 3 cm above
// it, a sphere resting on it and a tilted rectangle in front of the wall; all
// primitives lie within |x| <= 1.5, -1.6 <= y <= 0, 0.2 <= z <= 4. Intended
// view: LookAt(eye = (0, -3, -1.5), target = (0, 0, 2)) or nearby, fx about
// the image width; from there the floor is seen at <= ~60 degrees of slant
// (the wall hides the far floor), so only silhouettes and box faces seen
// edge-on are grazing. Every pixel of such a view hits something.
Scene MakeDemoScene();

// cam_from_world (OpenCV axes) of a camera at `eye` looking at `target`, with
// image "up" as close as possible to -`down` (world).
Rigid3d LookAt(const Vector3d& eye,
               const Vector3d& target,
               const Vector3d& down = Vector3d::UnitY());

// ---------------------------------------------------------------------------
// Rays.

struct RayHit {
  double t = 0.0;  // hit = origin + t * direction (direction not normalised)
  int primitive = -1;  // index into Scene::primitives
  Vector3d point = Vector3d::Zero();
  Vector3d normal = Vector3d::Zero();  // unit, world, facing the ray origin
};

// First intersection with t > t_min, or nullopt.
std::optional<RayHit> CastRay(const Scene& scene,
                              const Vector3d& origin,
                              const Vector3d& direction,
                              double t_min = 0.0);

// ---------------------------------------------------------------------------
// Cameras.

struct PixelRay {
  Vector3d world;   // direction in the world frame, unnormalised
  Vector3d camera;  // the same direction in the OpenCV camera frame
};

struct PointProjection {
  Vector2d pixel = Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
  double z = 0.0;         // OpenCV z of the point in this camera's frame
  bool in_front = false;  // z > 0 and on the forward half of its pixel ray
};

class RayCastCamera {
 public:
  // Throws std::invalid_argument on non-positive sizes, non-finite
  // parameters, zero focal lengths or a singular ray function.
  RayCastCamera(const Camera& camera, const Rigid3d& cam_from_world);

  int width() const { return width_; }
  int height() const { return height_; }
  const Camera& camera() const { return camera_; }
  const Rigid3d& cam_from_world() const { return cam_from_world_; }
  // Optical centre in world coordinates.
  const Vector3d& centre() const { return centre_; }

  // Ray through pixel centre (x, y), from the model definition.
  PixelRay Ray(double x, double y) const;

  // Pixel of a world point by the Cramer's-rule route (see the file comment).
  // The pixel is NaN when the point lies on the plane through the centre
  // parallel to the image plane (s = 0).
  PointProjection ProjectPoint(const Vector3d& world_point) const;

  // World point seen at pixel (x, y) with a stored depth value.
  Vector3d PointFromDepth(double x,
                          double y,
                          double depth,
                          DepthKind kind) const;

 private:
  Camera camera_;
  Rigid3d cam_from_world_;
  int width_ = 0;
  int height_ = 0;
  Vector3d centre_;
  // Affine ray function in world coordinates: d(x, y) = a + x b_x + y b_y.
  Vector3d ray_a_, ray_bx_, ray_by_;
  double ray_det_ = 0.0;  // det[a, b_x, b_y]
};

// ---------------------------------------------------------------------------
// Rendering and exact correspondences.

struct RenderResult {
  cv::Mat image;     // CV_8UC3, BGR (OpenCV order), Lambert-shaded texture;
                     // empty with RenderOptions::image = false
  cv::Mat depth;     // CV_32FC1 planar z (OpenCV frame); +inf: no hit
  cv::Mat distance;  // CV_32FC1 Euclidean distance to the centre; +inf: no hit
  cv::Mat depth64;   // CV_64FC1, the same in double precision
  cv::Mat distance64;  // CV_64FC1
  cv::Mat points;      // CV_64FC3 world hit points (x, y, z); NaN: no hit
  cv::Mat primitive;   // CV_32SC1 primitive id; -1: no hit
};

struct RenderOptions {
  // false: geometry only (image left empty), for tests that need no pixels;
  // the texture is most of the cost of a render.
  bool image = true;
};

RenderResult Render(const Scene& scene,
                    const RayCastCamera& camera,
                    const RenderOptions& options = {});

struct CorrespondenceOptions {
  // The ray from camera 1's centre toward X must not hit anything before
  // (1 - relative_epsilon) of the way to X.
  double relative_epsilon = 1e-6;
  // Rounding guard of the in-view rule: p1 is in view iff -tol <= x <= W - 1
  // + tol (same for y). The true p1 of a point exactly on the border (v = 0
  // on the last row of a rectified pair) comes out 1e-13 px beyond it after
  // rounding; 1e-9 px keeps it in view without changing any real decision
  // (x = W - 0.7 stays out).
  double in_view_tolerance = 1e-9;
};

struct CorrespondenceResult {
  // CV_64FC2 exact geometric flow p1 - p0 wherever X projects in front of
  // camera 1 (status kValid, kOutOfView or kOccluded), (0, 0) elsewhere. NOT
  // masked: use `valid` (or MaskedFlow) for the DESIGN.md §2 field.
  cv::Mat flow;
  cv::Mat status;  // CV_8UC1 CorrespondenceStatus (core/depth_flow.h)
  cv::Mat valid;   // CV_8UC1, 255 where status == kValid
  // CV_32FC2 flow with (0, 0) wherever invalid, as a FlowField would hold.
  cv::Mat MaskedFlow() const;
};

// For each img0 pixel: X = first hit of its ray; p1 = projection of X into
// camera 1. kNoDepth: no hit; kBehindTarget: X not in front of camera 1;
// kOutOfView: p1 outside img1; kOccluded: the ray from camera 1's centre
// toward X hits another surface first; kValid otherwise.
CorrespondenceResult Correspondence(const Scene& scene,
                                    const RayCastCamera& camera0,
                                    const RayCastCamera& camera1,
                                    const CorrespondenceOptions& options = {});

// Flow from a *stored* depth map through this file's own geometry (no scene,
// no occlusion test): X = PointFromDepth(p0, depth(p0)), p1 = ProjectPoint(X).
// This is the "ground truth from the values actually stored" of DESIGN.md §7.
// depth: CV_32FC1 or CV_64FC1, camera0-sized.
// Status: kNoDepth (not finite or <= 0), kBehindTarget, kOutOfView or kValid.
struct DepthProjectionResult {
  cv::Mat flow;    // CV_64FC2, defined wherever X is in front of camera 1
  cv::Mat status;  // CV_8UC1 CorrespondenceStatus (never kOccluded)
};
DepthProjectionResult ProjectDepthMap(
    const RayCastCamera& camera0,
    const cv::Mat& depth,
    DepthKind kind,
    const RayCastCamera& camera1,
    const CorrespondenceOptions& options = {});

// ---------------------------------------------------------------------------
// Rectified stereo.

// Two pinhole cameras with the same K; the right camera is the left one
// translated by `baseline` (> 0) along the left camera's +x axis.
struct StereoRig {
  PinholeCamera camera;
  Rigid3d left_from_world;
  double baseline = 0.1;

  Rigid3d RightFromWorld() const;
  RayCastCamera Left() const { return RayCastCamera(camera, left_from_world); }
  RayCastCamera Right() const {
    return RayCastCamera(camera, RightFromWorld());
  }
};

struct StereoResult {
  // CV_64FC1 disparity d = x_left - x_right (> 0) where valid, 0 elsewhere.
  cv::Mat disparity;
  cv::Mat status;  // CV_8UC1 CorrespondenceStatus of img0 -> img1
  cv::Mat valid;   // CV_8UC1, 255 valid
  // Largest |v| of the correspondence over valid pixels (0 up to rounding for
  // a rectified pair).
  double max_abs_vertical = 0.0;
  CorrespondenceResult correspondence;  // img0 -> img1
};

// Left reference: img0 = left, img1 = right, d = x0 - x1 = -u.
// Right reference: img0 = right, img1 = left, d = x1 - x0 = +u.
StereoResult StereoDisparity(const Scene& scene,
                             const StereoRig& rig,
                             StereoReference reference,
                             const CorrespondenceOptions& options = {});

}  // namespace panconvert
