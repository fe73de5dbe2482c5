#include "core/camera.h"

#include "core/check.h"

#include <Eigen/Geometry>
#include <Eigen/LU>

#include <cmath>

namespace panconvert {
namespace {

// Hypersim's pixel-centre normalisation: [u, v, 1] = N [x, y, 1] with
// u = (2x + 1) / W - 1 and v = 1 - (2y + 1) / H.
Matrix3d HypersimUvFromPixel(int width, int height) {
  Matrix3d n = Matrix3d::Zero();
  n(0, 0) = 2.0 / width;
  n(0, 2) = 1.0 / width - 1.0;
  n(1, 1) = -2.0 / height;
  n(1, 2) = 1.0 - 1.0 / height;
  n(2, 2) = 1.0;
  return n;
}

// Hypersim camera axes (x right, y up, z backward) -> OpenCV axes.
const Matrix3d& OpenCVFromHypersimAxes() {
  static const Matrix3d m = Vector3d(1.0, -1.0, -1.0).asDiagonal();
  return m;
}

}  // namespace

std::string_view CameraModelName(CameraModelId id) {
  switch (id) {
#define PANCONVERT_CAMERA_NAME(name, id, str) \
  case CameraModelId::name:                   \
    return str;
    PANCONVERT_CAMERA_MODELS(PANCONVERT_CAMERA_NAME)
#undef PANCONVERT_CAMERA_NAME
  }
  PANCONVERT_CHECK_MSG(false,
                       "unknown camera model id " << static_cast<int>(id));
}

CameraModelId CameraModelFromName(std::string_view name) {
#define PANCONVERT_CAMERA_FROM_NAME(enum_name, id, str) \
  if (name == str) return CameraModelId::enum_name;
  PANCONVERT_CAMERA_MODELS(PANCONVERT_CAMERA_FROM_NAME)
#undef PANCONVERT_CAMERA_FROM_NAME
  std::string known;
#define PANCONVERT_CAMERA_LIST(enum_name, id, str) known += " " str;
  PANCONVERT_CAMERA_MODELS(PANCONVERT_CAMERA_LIST)
#undef PANCONVERT_CAMERA_LIST
  PANCONVERT_CHECK_MSG(
      false, "unknown camera model '" << name << "'; known:" << known);
}

Matrix3d PinholeCamera::K() const {
  Matrix3d k;
  k << fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0;
  return k;
}

PinholeCamera PinholeCamera::SquarePixels(
    int width, int height, double focal, double cx, double cy) {
  PinholeCamera camera;
  camera.width = width;
  camera.height = height;
  camera.fx = camera.fy = focal;
  camera.cx = cx;
  camera.cy = cy;
  return camera;
}

PinholeCamera PinholeCamera::FromK(const Matrix3d& K, int width, int height) {
  PANCONVERT_CHECK_MSG(K(0, 1) == 0.0 && K(1, 0) == 0.0 && K(2, 0) == 0.0 &&
                           K(2, 1) == 0.0 && K(2, 2) == 1.0,
                       "K must be [fx 0 cx; 0 fy cy; 0 0 1], got\n"
                           << K);
  PinholeCamera camera;
  camera.width = width;
  camera.height = height;
  camera.fx = K(0, 0);
  camera.fy = K(1, 1);
  camera.cx = K(0, 2);
  camera.cy = K(1, 2);
  CheckCamera(camera);
  return camera;
}

CameraModelId ModelId(const Camera& camera) {
  return std::visit([](const auto& c) { return c.kModelId; }, camera);
}

int Width(const Camera& camera) {
  return std::visit([](const auto& c) { return c.width; }, camera);
}

int Height(const Camera& camera) {
  return std::visit([](const auto& c) { return c.height; }, camera);
}

void CheckCamera(const Camera& camera) {
  const int width = Width(camera);
  const int height = Height(camera);
  PANCONVERT_CHECK_MSG(
      width > 0 && height > 0,
      "camera size must be positive, got " << width << "x" << height);
  std::visit(Overloaded{[](const PinholeCamera& c) {
                          PANCONVERT_CHECK_MSG(
                              std::isfinite(c.fx) && std::isfinite(c.fy) &&
                                  std::isfinite(c.cx) && std::isfinite(c.cy),
                              "pinhole parameters must be finite");
                          PANCONVERT_CHECK_MSG(
                              c.fx != 0.0 && c.fy != 0.0,
                              "singular K: fx = " << c.fx << ", fy = " << c.fy);
                        },
                        [](const HypersimCamera& c) {
                          PANCONVERT_CHECK_MSG(c.cam_from_uv.allFinite(),
                                               "M_cam_from_uv must be finite");
                          const double det = c.cam_from_uv.determinant();
                          PANCONVERT_CHECK_MSG(
                              std::abs(det) > 1e-12,
                              "singular M_cam_from_uv (det " << det << ")");
                        }},
             camera);
}

Matrix3d RayFromPixelMatrix(const Camera& camera) {
  return std::visit(Overloaded{[](const PinholeCamera& c) -> Matrix3d {
                                 Matrix3d a;
                                 a << 1.0 / c.fx, 0.0, -c.cx / c.fx, 0.0,
                                     1.0 / c.fy, -c.cy / c.fy, 0.0, 0.0, 1.0;
                                 return a;
                               },
                               [](const HypersimCamera& c) -> Matrix3d {
                                 return OpenCVFromHypersimAxes() *
                                        c.cam_from_uv *
                                        HypersimUvFromPixel(c.width, c.height);
                               }},
                    camera);
}

Matrix3d PixelFromRayMatrix(const Camera& camera) {
  return std::visit(
      Overloaded{[](const PinholeCamera& c) -> Matrix3d { return c.K(); },
                 [&camera](const HypersimCamera&) -> Matrix3d {
                   return RayFromPixelMatrix(camera).inverse();
                 }},
      camera);
}

double FocalLengthX(const Camera& camera) {
  return std::visit(
      Overloaded{[](const PinholeCamera& c) { return std::abs(c.fx); },
                 [&camera](const HypersimCamera&) {
                   return 1.0 / std::abs(RayFromPixelMatrix(camera)(0, 0));
                 }},
      camera);
}

Vector3d PixelToRay(const Camera& camera, const Vector2d& pixel) {
  return RayFromPixelMatrix(camera) * pixel.homogeneous();
}

Vector3d Unproject(const Camera& camera,
                   const Vector2d& pixel,
                   double depth,
                   DepthKind kind) {
  const Vector3d ray = PixelToRay(camera, pixel);
  const double scale = kind == DepthKind::kPlanarZ ? ray.z() : ray.norm();
  return (depth / scale) * ray;
}

std::optional<Vector2d> Project(const Camera& camera,
                                const Vector3d& point_in_cam) {
  if (!(point_in_cam.z() > 0.0)) return std::nullopt;
  const Vector3d h = PixelFromRayMatrix(camera) * point_in_cam;
  if (!(h.z() > 0.0)) return std::nullopt;
  return h.hnormalized();
}

Vector2d ToIntegerCentre(const Vector2d& pixel, PixelCentre convention) {
  return convention == PixelCentre::kHalf ? Vector2d(pixel.array() - 0.5)
                                          : pixel;
}

PinholeCamera PinholeFromConvention(double fx,
                                    double fy,
                                    double cx,
                                    double cy,
                                    int width,
                                    int height,
                                    PixelCentre convention) {
  const Vector2d c = ToIntegerCentre(Vector2d(cx, cy), convention);
  PinholeCamera camera{width, height, fx, fy, c.x(), c.y()};
  CheckCamera(camera);
  return camera;
}

}  // namespace panconvert
