#pragma once

// Camera models: a small closed set, listed once in PANCONVERT_CAMERA_MODELS.
//
// Every model maps a pixel centre (x, y) (integer-centre convention: pixel
// (row i, column j) is at (x, y) = (j, i)) to a ray in the OpenCV camera frame
// (x right, y down, z forward). Both models are linear in homogeneous pixel
// coordinates: ray = RayFromPixelMatrix(camera) * [x, y, 1]^T, and projection
// is the inverse map followed by the perspective division. Dense kernels use
// the two 3x3 matrices directly.
//
//  - kPinhole: K = [fx 0 cx; 0 fy cy; 0 0 1], ray = K^-1 [x, y, 1].
//  - kHypersimProjective: Hypersim's per-scene M_cam_from_uv (apple/ml-hypersim
//    contrib/mikeroberts3000/metadata_camera_parameters.csv), which maps
//    (u, v, 1) with u, v in [-1, 1], v up, to a ray in Hypersim's camera frame
//    (x right, y up, z backward). Pixel centres: u = (2x + 1) / W - 1,
//    v = 1 - (2y + 1) / H. The OpenCV-frame ray is diag(1, -1, -1) M [u, v, 1].
//    Tilt-shift scenes (third row of M not (0, 0, -1)) are exact here, unlike
//    any K approximation.

#include "core/types.h"

#include <optional>
#include <string>
#include <string_view>
#include <variant>

namespace panconvert {

// X-macro list of camera models: (enum name, id, string name). The id values
// are stable (they are written to sample JSON as the model name).
#define PANCONVERT_CAMERA_MODELS(X) \
  X(kPinhole, 1, "pinhole")         \
  X(kHypersimProjective, 2, "hypersim_projective")

enum class CameraModelId {
#define PANCONVERT_CAMERA_ENUM(name, id, str) name = id,
  PANCONVERT_CAMERA_MODELS(PANCONVERT_CAMERA_ENUM)
#undef PANCONVERT_CAMERA_ENUM
};

std::string_view CameraModelName(CameraModelId id);
// Throws std::invalid_argument listing the known names.
CameraModelId CameraModelFromName(std::string_view name);

// Pinhole camera in the integer-centre convention.
struct PinholeCamera {
  static constexpr CameraModelId kModelId = CameraModelId::kPinhole;
  int width = 0;
  int height = 0;
  double fx = 0.0;
  double fy = 0.0;
  double cx = 0.0;
  double cy = 0.0;

  Matrix3d K() const;
  static PinholeCamera FromK(const Matrix3d& K, int width, int height);
  // fx = fy = `focal` (square pixels, as the synthetic rigs and Scene Flow's
  // camera have).
  static PinholeCamera SquarePixels(
      int width, int height, double focal, double cx, double cy);
};

// Hypersim's projective camera, per scene (see the header comment).
struct HypersimCamera {
  static constexpr CameraModelId kModelId = CameraModelId::kHypersimProjective;
  int width = 1024;
  int height = 768;
  // M_cam_from_uv as stored in metadata_camera_parameters.csv (row-major
  // M_cam_from_uv_00 .. _22), Hypersim camera axes.
  Matrix3d cam_from_uv = Matrix3d::Identity();
};

using Camera = std::variant<PinholeCamera, HypersimCamera>;

// Visitor built from lambdas, for std::visit over Camera.
template <class... Ts>
struct Overloaded : Ts... {
  using Ts::operator()...;
};
template <class... Ts>
Overloaded(Ts...) -> Overloaded<Ts...>;

// What a depth map's values measure.
enum class DepthKind {
  kPlanarZ,      // distance along the optical axis (z in the OpenCV frame)
  kRayDistance,  // Euclidean distance to the optical centre (Hypersim, Kubric)
};

CameraModelId ModelId(const Camera& camera);
int Width(const Camera& camera);
int Height(const Camera& camera);

// Throws std::invalid_argument when sizes are not positive, parameters are not
// finite, focal lengths are zero or the ray matrix is singular.
void CheckCamera(const Camera& camera);

// ray (OpenCV frame, unnormalised) = RayFromPixelMatrix * [x, y, 1]^T.
Matrix3d RayFromPixelMatrix(const Camera& camera);
// [x, y, 1] ~ PixelFromRayMatrix * point_in_cam (inverse of the above).
Matrix3d PixelFromRayMatrix(const Camera& camera);

// Horizontal focal length in pixels: fx for pinhole cameras, 1 / A(0, 0) of
// the ray matrix for projective ones (exact for Hypersim's standard scenes,
// an approximation for tilt-shift scenes). Used only for thresholds.
double FocalLengthX(const Camera& camera);

// Ray through pixel centre (x, y), OpenCV frame, unnormalised.
Vector3d PixelToRay(const Camera& camera, const Vector2d& pixel);

// 3D point in the camera frame seen at `pixel` with the given depth value.
Vector3d Unproject(const Camera& camera,
                   const Vector2d& pixel,
                   double depth,
                   DepthKind kind);

// Pixel where `point_in_cam` projects, or nullopt if the point is not in front
// of the camera (z <= 0 or on the backward half of its ray). No view test.
std::optional<Vector2d> Project(const Camera& camera,
                                const Vector3d& point_in_cam);

// The in-view rule of DESIGN.md §2: 0 <= x <= W - 1 and 0 <= y <= H - 1.
inline bool InView(int width, int height, double x, double y) {
  return x >= 0.0 && y >= 0.0 && x <= width - 1.0 && y <= height - 1.0;
}
inline bool InView(const Camera& camera, const Vector2d& pixel) {
  return InView(Width(camera), Height(camera), pixel.x(), pixel.y());
}

// Where a dataset puts the centre of its first pixel.
enum class PixelCentre {
  kInteger,  // (0, 0): ours, OpenCV, KITTI, most flow datasets
  kHalf,     // (0.5, 0.5): COLMAP, MegaDepth
};

// Converts a pixel coordinate from the given convention to ours.
Vector2d ToIntegerCentre(const Vector2d& pixel, PixelCentre convention);

// A pinhole camera whose principal point is given in `convention` (e.g.
// COLMAP's PINHOLE params fx, fy, cx, cy with half-pixel centres).
PinholeCamera PinholeFromConvention(double fx,
                                    double fy,
                                    double cx,
                                    double cy,
                                    int width,
                                    int height,
                                    PixelCentre convention);

}  // namespace panconvert
