#include "synth/ray_caster.h"

#include "core/check.h"

#include <Eigen/Geometry>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace panconvert {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Fixed 64-bit mixer (the SplitMix64 step): identical on every platform, used
// only to derive texture parameters from a seed.
class SeedStream {
 public:
  explicit SeedStream(uint64_t seed) : state_(seed) {}
  uint64_t Next() {
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }
  // Uniform in [0, 1) from the top 53 bits.
  double Uniform() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }

 private:
  uint64_t state_;
};

// det[c0 c1 c2] = c0 . (c1 x c2).
double Det3(const Vector3d& c0, const Vector3d& c1, const Vector3d& c2) {
  return c0.dot(c1.cross(c2));
}

// Unit normal facing the ray (n . d < 0).
Vector3d FacingUnit(const Vector3d& normal, const Vector3d& direction) {
  const Vector3d n = normal.normalized();
  return n.dot(direction) > 0.0 ? Vector3d(-n) : n;
}

struct ShapeHit {
  double t = kInf;
  Vector3d normal = Vector3d::Zero();  // any length, any side
};

std::optional<ShapeHit> IntersectShape(const PlaneShape& plane,
                                       const Vector3d& o,
                                       const Vector3d& d,
                                       double t_min) {
  const double denom = plane.normal.dot(d);
  if (denom == 0.0) return std::nullopt;
  const double t = plane.normal.dot(plane.point - o) / denom;
  if (!(t > t_min) || !std::isfinite(t)) return std::nullopt;
  return ShapeHit{t, plane.normal};
}

std::optional<ShapeHit> IntersectShape(const RectangleShape& rect,
                                       const Vector3d& o,
                                       const Vector3d& d,
                                       double t_min) {
  const Vector3d n = rect.half_u.cross(rect.half_v);
  const double denom = n.dot(d);
  if (denom == 0.0) return std::nullopt;
  const double t = n.dot(rect.centre - o) / denom;
  if (!(t > t_min) || !std::isfinite(t)) return std::nullopt;
  const Vector3d q = o + t * d - rect.centre;
  const double a = q.dot(rect.half_u) / rect.half_u.squaredNorm();
  const double b = q.dot(rect.half_v) / rect.half_v.squaredNorm();
  if (std::abs(a) > 1.0 || std::abs(b) > 1.0) return std::nullopt;
  return ShapeHit{t, n};
}

// Slab method in the box frame.
std::optional<ShapeHit> IntersectShape(const BoxShape& box,
                                       const Vector3d& o,
                                       const Vector3d& d,
                                       double t_min) {
  const Matrix3d& r = box.world_from_box.rotation;
  const Vector3d ol = r.transpose() * (o - box.world_from_box.translation);
  const Vector3d dl = r.transpose() * d;
  double t_near = -kInf;
  double t_far = kInf;
  int near_axis = -1;
  int far_axis = -1;
  for (int i = 0; i < 3; ++i) {
    const double h = box.half_extents[i];
    if (dl[i] == 0.0) {
      if (std::abs(ol[i]) > h) return std::nullopt;
      continue;
    }
    double t1 = (-h - ol[i]) / dl[i];
    double t2 = (h - ol[i]) / dl[i];
    if (t1 > t2) std::swap(t1, t2);
    if (t1 > t_near) {
      t_near = t1;
      near_axis = i;
    }
    if (t2 < t_far) {
      t_far = t2;
      far_axis = i;
    }
  }
  if (t_near > t_far) return std::nullopt;
  double t = 0.0;
  int axis = -1;
  if (t_near > t_min) {
    t = t_near;
    axis = near_axis;
  } else if (t_far > t_min) {
    t = t_far;
    axis = far_axis;
  } else {
    return std::nullopt;
  }
  if (axis < 0 || !std::isfinite(t)) return std::nullopt;
  Vector3d nl = Vector3d::Zero();
  nl[axis] = 1.0;
  return ShapeHit{t, r * nl};
}

// Roots of |o + t d - c|^2 = r^2 with the cancellation-free quadratic formula.
std::optional<ShapeHit> IntersectShape(const SphereShape& sphere,
                                       const Vector3d& o,
                                       const Vector3d& d,
                                       double t_min) {
  const Vector3d oc = o - sphere.centre;
  const double a = d.squaredNorm();
  const double half_b = oc.dot(d);
  const double c = oc.squaredNorm() - sphere.radius * sphere.radius;
  const double disc = half_b * half_b - a * c;
  if (!(disc >= 0.0) || a == 0.0) return std::nullopt;
  const double q = -(half_b + std::copysign(std::sqrt(disc), half_b));
  double t1 = q / a;
  double t2 = q != 0.0 ? c / q : t1;
  if (t1 > t2) std::swap(t1, t2);
  double t = 0.0;
  if (t1 > t_min) {
    t = t1;
  } else if (t2 > t_min) {
    t = t2;
  } else {
    return std::nullopt;
  }
  return ShapeHit{t, o + t * d - sphere.centre};
}

bool InImage(int width, int height, const Vector2d& p, double tol) {
  return p.x() >= -tol && p.y() >= -tol && p.x() <= width - 1.0 + tol &&
         p.y() <= height - 1.0 + tol;
}

double Shade(const Scene& scene, const Vector3d& unit_normal) {
  const Vector3d l = scene.light_direction.normalized();
  return scene.ambient +
         (1.0 - scene.ambient) * std::max(0.0, unit_normal.dot(l));
}

uint8_t ToByte(double value) {
  return static_cast<uint8_t>(std::lround(std::clamp(value, 0.0, 1.0) * 255.0));
}

// Rows are independent; TBB splits them over its workers. Every pixel is
// computed the same way whatever the split, so results are deterministic.
template <class Fn>
void ForEachRow(int rows, const Fn& fn) {
  tbb::parallel_for(tbb::blocked_range<int>(0, rows, 8),
                    [&](const tbb::blocked_range<int>& range) {
                      for (int row = range.begin(); row < range.end(); ++row) {
                        fn(row);
                      }
                    });
}

// The model parameters the ray function divides by or multiplies with:
// finite, and non-zero focal lengths.
void CheckModelParameters(const Camera& camera) {
  std::visit(Overloaded{[](const PinholeCamera& c) {
                          PANCONVERT_CHECK_MSG(
                              std::isfinite(c.fx) && std::isfinite(c.fy) &&
                                  std::isfinite(c.cx) && std::isfinite(c.cy),
                              "ray caster: pinhole parameters must be finite");
                          PANCONVERT_CHECK_MSG(
                              c.fx != 0.0 && c.fy != 0.0,
                              "ray caster: zero focal length (fx "
                                  << c.fx << ", fy " << c.fy << ")");
                        },
                        [](const HypersimCamera& c) {
                          PANCONVERT_CHECK_MSG(
                              c.cam_from_uv.allFinite(),
                              "ray caster: M_cam_from_uv must be finite");
                        }},
             camera);
}

// The ray through pixel (x, y) in the camera's OpenCV frame (x right, y
// down, z forward), unnormalised: z = 1 for a pinhole.
Vector3d CameraFrameRay(const Camera& camera, double x, double y) {
  return std::visit(
      Overloaded{[&](const PinholeCamera& c) {
                   return Vector3d((x - c.cx) / c.fx, (y - c.cy) / c.fy, 1.0);
                 },
                 [&](const HypersimCamera& c) {
                   const double u = (2.0 * x + 1.0) / c.width - 1.0;
                   const double v = 1.0 - (2.0 * y + 1.0) / c.height;
                   const Vector3d hypersim =
                       c.cam_from_uv * Vector3d(u, v, 1.0);
                   // Hypersim axes (x right, y up, z back) -> OpenCV axes.
                   return Vector3d(hypersim.x(), -hypersim.y(), -hypersim.z());
                 }},
      camera);
}

}  // namespace

// ---------------------------------------------------------------------------
// Texture and scene.

Texture Texture::FromSeed(const Vector3d& colour, uint64_t seed) {
  SeedStream stream(seed * 0x2545F4914F6CDD1DULL + 0x1234567ULL);
  Texture texture;
  texture.colour = colour;
  texture.checker_cell = stream.Uniform(0.22, 0.38);
  const double a = stream.Uniform(0.3, 1.2);
  const double b = stream.Uniform(0.3, 1.2);
  const double c = stream.Uniform(0.3, 1.2);
  texture.checker_rotation = (Eigen::AngleAxisd(a, Vector3d::UnitZ()) *
                              Eigen::AngleAxisd(b, Vector3d::UnitY()) *
                              Eigen::AngleAxisd(c, Vector3d::UnitX()))
                                 .toRotationMatrix();
  for (int i = 0; i < 3; ++i)
    texture.checker_offset[i] = stream.Uniform(0.0, 1.0);
  for (int k = 0; k < kNumWaves; ++k) {
    Vector3d dir;
    do {
      dir = Vector3d(stream.Uniform(-1.0, 1.0),
                     stream.Uniform(-1.0, 1.0),
                     stream.Uniform(-1.0, 1.0));
    } while (dir.norm() < 0.3 || dir.norm() > 1.0);
    const double wavelength = stream.Uniform(0.1, 0.5);
    texture.wave_vectors[k] =
        dir.normalized() * (2.0 * std::numbers::pi / wavelength);
    texture.wave_phases[k] = stream.Uniform(0.0, 2.0 * std::numbers::pi);
  }
  return texture;
}

Vector3d Texture::Evaluate(const Vector3d& point) const {
  const Vector3d q = checker_rotation * (point / checker_cell) + checker_offset;
  double checker = 1.0;
  for (int i = 0; i < 3; ++i) {
    checker *= std::tanh(3.0 * std::sin(std::numbers::pi * q[i]));
  }
  Vector3d out;
  for (int channel = 0; channel < 3; ++channel) {
    double pattern = 0.6 + checker_contrast * checker;
    for (int k = 0; k < kNumWaves; ++k) {
      pattern +=
          wave_amplitude * std::sin(wave_vectors[k].dot(point) +
                                    wave_phases[k] + 2.1 * channel * (k + 1));
    }
    out[channel] = colour[channel] * pattern;
  }
  return out;
}

int Scene::Add(const Shape& shape, const Vector3d& colour) {
  const int id = static_cast<int>(primitives.size());
  primitives.push_back({shape, Texture::FromSeed(colour, id)});
  return id;
}

Scene MakeDemoScene() {
  Scene scene;
  // Floor y = 0 (world y points down, so objects stand at y < 0) and a back
  // wall z = 4.
  scene.Add(PlaneShape{Vector3d(0.0, 0.0, 0.0), Vector3d(0.0, -1.0, 0.0)},
            Vector3d(0.75, 0.7, 0.55));
  scene.Add(PlaneShape{Vector3d(0.0, 0.0, 4.0), Vector3d(0.0, 0.0, -1.0)},
            Vector3d(0.55, 0.7, 0.85));
  // Axis-aligned box on the floor.
  scene.Add(BoxShape{Rigid3d{Matrix3d::Identity(), Vector3d(-0.95, -0.4, 1.3)},
                     Vector3d(0.4, 0.4, 0.4)},
            Vector3d(0.9, 0.35, 0.3));
  // Posed box, rotated about the vertical axis and tipped a little.
  const Matrix3d box_rotation = (Eigen::AngleAxisd(0.5, Vector3d::UnitY()) *
                                 Eigen::AngleAxisd(0.15, Vector3d::UnitZ()))
                                    .toRotationMatrix();
  scene.Add(BoxShape{Rigid3d{box_rotation, Vector3d(0.95, -0.45, 2.3)},
                     Vector3d(0.5, 0.35, 0.3)},
            Vector3d(0.35, 0.8, 0.4));
  // Sphere resting on the floor.
  scene.Add(SphereShape{Vector3d(0.1, -0.5, 0.7), 0.5},
            Vector3d(0.95, 0.85, 0.3));
  // Tilted rectangle standing in front of the wall.
  scene.Add(RectangleShape{Vector3d(-0.2, -1.1, 3.2),
                           Vector3d(0.7, 0.0, 0.25),
                           Vector3d(0.0, -0.5, 0.12)},
            Vector3d(0.6, 0.4, 0.9));
  return scene;
}

Rigid3d LookAt(const Vector3d& eye,
               const Vector3d& target,
               const Vector3d& down) {
  const Vector3d z = (target - eye).normalized();
  const Vector3d y = (down - down.dot(z) * z).normalized();
  const Vector3d x = y.cross(z);
  Rigid3d pose;
  pose.rotation.row(0) = x.transpose();
  pose.rotation.row(1) = y.transpose();
  pose.rotation.row(2) = z.transpose();
  pose.translation = -(pose.rotation * eye);
  return pose;
}

// ---------------------------------------------------------------------------
// Rays.

std::optional<RayHit> CastRay(const Scene& scene,
                              const Vector3d& origin,
                              const Vector3d& direction,
                              double t_min) {
  std::optional<RayHit> best;
  for (size_t i = 0; i < scene.primitives.size(); ++i) {
    const std::optional<ShapeHit> hit = std::visit(
        [&](const auto& shape) {
          return IntersectShape(shape, origin, direction, t_min);
        },
        scene.primitives[i].shape);
    if (hit && (!best || hit->t < best->t)) {
      best = RayHit{hit->t, static_cast<int>(i), Vector3d::Zero(), hit->normal};
    }
  }
  if (best) {
    best->point = origin + best->t * direction;
    best->normal = FacingUnit(best->normal, direction);
  }
  return best;
}

// ---------------------------------------------------------------------------
// Cameras.

RayCastCamera::RayCastCamera(const Camera& camera,
                             const Rigid3d& cam_from_world)
    : camera_(camera), cam_from_world_(cam_from_world) {
  CheckModelParameters(camera_);
  width_ = std::visit([](const auto& c) { return c.width; }, camera_);
  height_ = std::visit([](const auto& c) { return c.height; }, camera_);
  PANCONVERT_CHECK_MSG(width_ > 0 && height_ > 0,
                       "ray caster: camera size must be positive, got "
                           << width_ << "x" << height_);
  const Matrix3d& r = cam_from_world_.rotation;
  PANCONVERT_CHECK_MSG(
      r.allFinite() && cam_from_world_.translation.allFinite() &&
          (r.transpose() * r - Matrix3d::Identity()).cwiseAbs().maxCoeff() <
              1e-9 &&
          Det3(r.col(0), r.col(1), r.col(2)) > 0.0,
      "ray caster: cam_from_world must be a finite proper rigid motion");
  centre_ = -(r.transpose() * cam_from_world_.translation);
  // The ray function is affine in (x, y) for both models; read it off at
  // three image corners (differences over the whole width keep the rounding
  // of b_x, b_y relative to |a| / W rather than |a|).
  const double span_x = std::max(width_ - 1, 1);
  const double span_y = std::max(height_ - 1, 1);
  ray_a_ = Ray(0.0, 0.0).world;
  ray_bx_ = (Ray(span_x, 0.0).world - ray_a_) / span_x;
  ray_by_ = (Ray(0.0, span_y).world - ray_a_) / span_y;
  ray_det_ = Det3(ray_a_, ray_bx_, ray_by_);
  const double scale = ray_a_.norm() * ray_bx_.norm() * ray_by_.norm();
  PANCONVERT_CHECK_MSG(
      std::isfinite(ray_det_) && std::abs(ray_det_) > 1e-12 * scale,
      "ray caster: singular ray function (det " << ray_det_ << ")");
}

PixelRay RayCastCamera::Ray(double x, double y) const {
  const Vector3d camera_dir = CameraFrameRay(camera_, x, y);
  return {cam_from_world_.rotation.transpose() * camera_dir, camera_dir};
}

PointProjection RayCastCamera::ProjectPoint(const Vector3d& world_point) const {
  // X - C = s (a + x b_x + y b_y): unknowns (s, s x, s y), Cramer's rule.
  const Vector3d p = world_point - centre_;
  const double s_det = Det3(p, ray_bx_, ray_by_);
  const double sx_det = Det3(ray_a_, p, ray_by_);
  const double sy_det = Det3(ray_a_, ray_bx_, p);
  PointProjection out;
  out.z = cam_from_world_.rotation.row(2).dot(p);
  if (s_det == 0.0) return out;
  out.pixel = Vector2d(sx_det / s_det, sy_det / s_det);
  const double s = s_det / ray_det_;
  out.in_front = s > 0.0 && out.z > 0.0;
  return out;
}

Vector3d RayCastCamera::PointFromDepth(double x,
                                       double y,
                                       double depth,
                                       DepthKind kind) const {
  const PixelRay ray = Ray(x, y);
  const double scale =
      kind == DepthKind::kPlanarZ ? ray.camera.z() : ray.camera.norm();
  return centre_ + (depth / scale) * ray.world;
}

// ---------------------------------------------------------------------------
// Rendering and correspondences.

RenderResult Render(const Scene& scene,
                    const RayCastCamera& camera,
                    const RenderOptions& options) {
  const int w = camera.width();
  const int h = camera.height();
  RenderResult out;
  if (options.image) out.image.create(h, w, CV_8UC3);
  out.depth.create(h, w, CV_32FC1);
  out.distance.create(h, w, CV_32FC1);
  out.depth64.create(h, w, CV_64FC1);
  out.distance64.create(h, w, CV_64FC1);
  out.points.create(h, w, CV_64FC3);
  out.primitive.create(h, w, CV_32SC1);
  ForEachRow(h, [&](int row) {
    for (int col = 0; col < w; ++col) {
      const PixelRay ray = camera.Ray(col, row);
      const std::optional<RayHit> hit =
          CastRay(scene, camera.centre(), ray.world, 0.0);
      Vector3d rgb = scene.background;
      double z = kInf;
      double r = kInf;
      cv::Vec3d point(kNaN, kNaN, kNaN);
      int id = -1;
      if (hit) {
        z = hit->t * ray.camera.z();
        r = hit->t * ray.camera.norm();
        point = cv::Vec3d(hit->point.x(), hit->point.y(), hit->point.z());
        id = hit->primitive;
        if (options.image) {
          rgb = scene.primitives[id].texture.Evaluate(hit->point) *
                Shade(scene, hit->normal);
        }
      }
      if (options.image) {
        out.image.at<cv::Vec3b>(row, col) =
            cv::Vec3b(ToByte(rgb[2]), ToByte(rgb[1]), ToByte(rgb[0]));
      }
      out.depth.at<float>(row, col) = static_cast<float>(z);
      out.distance.at<float>(row, col) = static_cast<float>(r);
      out.depth64.at<double>(row, col) = z;
      out.distance64.at<double>(row, col) = r;
      out.points.at<cv::Vec3d>(row, col) = point;
      out.primitive.at<int32_t>(row, col) = id;
    }
  });
  return out;
}

cv::Mat CorrespondenceResult::MaskedFlow() const {
  cv::Mat out(flow.size(), CV_32FC2, cv::Scalar(0.0f, 0.0f));
  for (int row = 0; row < flow.rows; ++row) {
    for (int col = 0; col < flow.cols; ++col) {
      if (valid.at<uint8_t>(row, col) == kValid) {
        const cv::Vec2d f = flow.at<cv::Vec2d>(row, col);
        out.at<cv::Vec2f>(row, col) =
            cv::Vec2f(static_cast<float>(f[0]), static_cast<float>(f[1]));
      }
    }
  }
  return out;
}

namespace {

// Where camera1 sees the world point seen at (col, row) of the source view:
// kBehindTarget, kOutOfView, or kValid (before any occlusion test). Unless
// behind camera 1, *flow = the point's image in camera 1 minus (col, row).
// Shared by the ray-cast correspondences and the depth-map projection so that
// both judge a target pixel the same way.
CorrespondenceStatus ProjectIntoTarget(const RayCastCamera& camera1,
                                       const Vector3d& point,
                                       int col,
                                       int row,
                                       const CorrespondenceOptions& options,
                                       cv::Vec2d* flow) {
  const PointProjection proj = camera1.ProjectPoint(point);
  if (!proj.in_front) return CorrespondenceStatus::kBehindTarget;
  *flow = cv::Vec2d(proj.pixel.x() - col, proj.pixel.y() - row);
  if (!InImage(camera1.width(),
               camera1.height(),
               proj.pixel,
               options.in_view_tolerance)) {
    return CorrespondenceStatus::kOutOfView;
  }
  return CorrespondenceStatus::kValid;
}

}  // namespace

CorrespondenceResult Correspondence(const Scene& scene,
                                    const RayCastCamera& camera0,
                                    const RayCastCamera& camera1,
                                    const CorrespondenceOptions& options) {
  const int w = camera0.width();
  const int h = camera0.height();
  CorrespondenceResult out;
  out.flow.create(h, w, CV_64FC2);
  out.flow.setTo(cv::Scalar(0.0, 0.0));
  out.status.create(h, w, CV_8UC1);
  out.valid.create(h, w, CV_8UC1);
  out.valid.setTo(cv::Scalar(kInvalid));
  ForEachRow(h, [&](int row) {
    for (int col = 0; col < w; ++col) {
      CorrespondenceStatus status = CorrespondenceStatus::kValid;
      const std::optional<RayHit> hit =
          CastRay(scene, camera0.centre(), camera0.Ray(col, row).world, 0.0);
      if (!hit) {
        status = CorrespondenceStatus::kNoDepth;
      } else {
        status = ProjectIntoTarget(camera1,
                                   hit->point,
                                   col,
                                   row,
                                   options,
                                   &out.flow.at<cv::Vec2d>(row, col));
        if (status == CorrespondenceStatus::kValid) {
          // Parametrised so that t = 1 is X itself.
          const Vector3d toward = hit->point - camera1.centre();
          const std::optional<RayHit> first =
              CastRay(scene, camera1.centre(), toward, 0.0);
          if (first && first->t < 1.0 - options.relative_epsilon) {
            status = CorrespondenceStatus::kOccluded;
          }
        }
      }
      out.status.at<uint8_t>(row, col) = static_cast<uint8_t>(status);
      if (status == CorrespondenceStatus::kValid) {
        out.valid.at<uint8_t>(row, col) = kValid;
      }
    }
  });
  return out;
}

DepthProjectionResult ProjectDepthMap(const RayCastCamera& camera0,
                                      const cv::Mat& depth,
                                      DepthKind kind,
                                      const RayCastCamera& camera1,
                                      const CorrespondenceOptions& options) {
  PANCONVERT_CHECK_MSG(
      depth.rows == camera0.height() && depth.cols == camera0.width() &&
          (depth.type() == CV_32FC1 || depth.type() == CV_64FC1),
      "ray caster: depth must be CV_32FC1 or CV_64FC1 of size "
          << camera0.width() << "x" << camera0.height());
  const int w = camera0.width();
  const int h = camera0.height();
  DepthProjectionResult out;
  out.flow.create(h, w, CV_64FC2);
  out.flow.setTo(cv::Scalar(0.0, 0.0));
  out.status.create(h, w, CV_8UC1);
  ForEachRow(h, [&](int row) {
    for (int col = 0; col < w; ++col) {
      const double value = depth.type() == CV_32FC1
                               ? static_cast<double>(depth.at<float>(row, col))
                               : depth.at<double>(row, col);
      CorrespondenceStatus status = CorrespondenceStatus::kValid;
      if (!std::isfinite(value) || !(value > 0.0)) {
        status = CorrespondenceStatus::kNoDepth;
      } else {
        status =
            ProjectIntoTarget(camera1,
                              camera0.PointFromDepth(col, row, value, kind),
                              col,
                              row,
                              options,
                              &out.flow.at<cv::Vec2d>(row, col));
      }
      out.status.at<uint8_t>(row, col) = static_cast<uint8_t>(status);
    }
  });
  return out;
}

// ---------------------------------------------------------------------------
// Stereo.

Rigid3d StereoRig::RightFromWorld() const {
  // X_right = X_left - (b, 0, 0).
  return {left_from_world.rotation,
          left_from_world.translation - Vector3d(baseline, 0.0, 0.0)};
}

StereoResult StereoDisparity(const Scene& scene,
                             const StereoRig& rig,
                             StereoReference reference,
                             const CorrespondenceOptions& options) {
  PANCONVERT_CHECK_MSG(
      rig.baseline > 0.0 && std::isfinite(rig.baseline),
      "ray caster: stereo baseline must be positive, got " << rig.baseline);
  const RayCastCamera left = rig.Left();
  const RayCastCamera right = rig.Right();
  const bool left_ref = reference == StereoReference::kLeft;
  StereoResult out;
  out.correspondence = left_ref ? Correspondence(scene, left, right, options)
                                : Correspondence(scene, right, left, options);
  out.status = out.correspondence.status;
  out.valid = out.correspondence.valid;
  out.disparity.create(out.status.size(), CV_64FC1);
  out.disparity.setTo(cv::Scalar(0.0));
  for (int row = 0; row < out.status.rows; ++row) {
    for (int col = 0; col < out.status.cols; ++col) {
      if (out.valid.at<uint8_t>(row, col) != kValid) continue;
      const cv::Vec2d f = out.correspondence.flow.at<cv::Vec2d>(row, col);
      // d = x_left - x_right.
      out.disparity.at<double>(row, col) = left_ref ? -f[0] : f[0];
      out.max_abs_vertical = std::max(out.max_abs_vertical, std::abs(f[1]));
    }
  }
  return out;
}

}  // namespace panconvert
