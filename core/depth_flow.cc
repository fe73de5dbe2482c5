#include "core/depth_flow.h"

#include "core/check.h"
#include "core/depth_flow_levels.h"
#include "core/depth_flow_rows.h"
#include "core/float_image.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

namespace panconvert {
namespace {

// Rows per TBB task: large enough to amortise scheduling, small enough to
// balance two cores on 768-row images.
constexpr int kRowGrain = 16;

// A 3-vector that is linear in homogeneous pixel coordinates: value at (x, y)
// is base + x * dx with base = m * (0, y, 1). Evaluating it directly (not by
// repeated addition) keeps every pixel exact to double rounding.
struct RowLinear {
  Vector3d base;
  Vector3d dx;

  RowLinear(const Matrix3d& m, double y)
      : base(m.col(1) * y + m.col(2)), dx(m.col(0)) {}
  Vector3d At(double x) const { return base + x * dx; }
};

// One row of DistanceToPlanarDepth: z = r * ray.z / |ray| with ray = base +
// x * dx, in double (the same operations as RowLinear::At and Eigen's
// norm). Cloned for AVX-512 and AVX2 so that the compiler's vectorised
// division and square root run where the processor has them; with
// -ffp-contract=off and -fno-math-errno (core/CMakeLists.txt) every clone
// rounds as the scalar code does (core/depth_flow_test.cc compares them).
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
__attribute__((target_clones("avx512f", "avx2", "default")))
#endif
void DistanceToPlanarRow(const float* src,
                         float* dst,
                         int n,
                         const double* base,
                         const double* dx) {
  const double b0 = base[0], b1 = base[1], b2 = base[2];
  const double d0 = dx[0], d1 = dx[1], d2 = dx[2];
  for (int x = 0; x < n; ++x) {
    const double xd = x;
    const double rx = b0 + xd * d0;
    const double ry = b1 + xd * d1;
    const double rz = b2 + xd * d2;
    const double norm = std::sqrt(rx * rx + ry * ry + rz * rz);
    dst[x] = static_cast<float>(static_cast<double>(src[x]) * (rz / norm));
  }
}

// Arguments shared by both directions: two valid cameras and a rigid pose.
void CheckPosedPair(const Camera& camera0,
                    const Camera& camera1,
                    const Rigid3d& cam1_from_cam0) {
  CheckCamera(camera0);
  CheckCamera(camera1);
  CheckRotation(cam1_from_cam0.rotation);
  PANCONVERT_CHECK_MSG(cam1_from_cam0.translation.allFinite(),
                       "cam1_from_cam0 translation is not finite");
}

using depth_flow_rows::Geometry;
using depth_flow_rows::RowCoefficients;

// DepthPoseToFlow's input checks; returns depth0 as float32 and
// *depth1_float = depth1 as float32 (empty without the occlusion test).
cv::Mat CheckedDepthMaps(const Camera& camera0,
                         const cv::Mat& depth0,
                         const Camera& camera1,
                         const cv::Mat& depth1,
                         const DepthToFlowOptions& options,
                         cv::Mat* depth1_float) {
  const cv::Mat d0 = SingleChannelAsFloat32(depth0, "depth0");
  PANCONVERT_CHECK_MSG(d0.cols == Width(camera0) && d0.rows == Height(camera0),
                       "depth0 is " << d0.cols << "x" << d0.rows
                                    << " but camera 0 is " << Width(camera0)
                                    << "x" << Height(camera0));
  if (!depth1.empty()) {
    cv::Mat& d1 = *depth1_float;
    d1 = SingleChannelAsFloat32(depth1, "depth1");
    PANCONVERT_CHECK_MSG(
        d1.cols == Width(camera1) && d1.rows == Height(camera1),
        "depth1 is " << d1.cols << "x" << d1.rows << " but camera 1 is "
                     << Width(camera1) << "x" << Height(camera1));
  }
  PANCONVERT_CHECK_MSG(
      options.occlusion_threshold >= 0.0,
      "occlusion_threshold must be >= 0, got " << options.occlusion_threshold);
  return d0;
}

// DepthPoseToFlow's projection: X1 = s * (R ray0) + t with s the per-pixel
// scale of ray0, and the homogeneous target pixel h = B X1 = s * (B R ray0)
// + B t, every matrix acting on homogeneous pixels of camera 0.
struct PosedProjection {
  Matrix3d ray0_from_pixel;     // ray0
  Matrix3d point_from_pixel;    // R ray0
  Matrix3d pixel1_from_pixel0;  // B R ray0
  Vector3d t;
  Vector3d b;  // B t
};

PosedProjection MakePosedProjection(const Camera& camera0,
                                    const Camera& camera1,
                                    const Rigid3d& cam1_from_cam0) {
  PosedProjection p;
  p.ray0_from_pixel = RayFromPixelMatrix(camera0);
  p.point_from_pixel = cam1_from_cam0.rotation * p.ray0_from_pixel;
  const Matrix3d pixel1_from_ray = PixelFromRayMatrix(camera1);
  p.pixel1_from_pixel0 = pixel1_from_ray * p.point_from_pixel;
  p.t = cam1_from_cam0.translation;
  p.b = pixel1_from_ray * p.t;
  return p;
}

// kPinholePlanar where its conditions hold exactly (see Geometry).
Geometry ChooseGeometry(const PosedProjection& p, bool planar) {
  const bool pinhole_planar =
      planar && p.ray0_from_pixel.row(2) == Eigen::RowVector3d(0.0, 0.0, 1.0) &&
      p.point_from_pixel.row(2) == p.pixel1_from_pixel0.row(2) &&
      p.t.z() == p.b.z();
  return pinhole_planar ? Geometry::kPinholePlanar
         : planar       ? Geometry::kPlanar
                        : Geometry::kDistance;
}

// The coefficients that are the same on every row; d1 is empty without the
// occlusion test.
RowCoefficients ConstantCoefficients(const PosedProjection& p,
                                     const Camera& camera1,
                                     const cv::Mat& d1,
                                     double threshold) {
  const bool occlusion_test = !d1.empty();
  RowCoefficients c;
  for (int i = 0; i < 3; ++i) {
    c.ray1[i] = p.ray0_from_pixel(i, 0);
    c.point1[i] = p.point_from_pixel(i, 0);
    c.pixel1[i] = p.pixel1_from_pixel0(i, 0);
    c.t[i] = p.t[i];
    c.b[i] = p.b[i];
  }
  c.x_max = Width(camera1) - 1.0;
  c.y_max = Height(camera1) - 1.0;
  c.depth1 = occlusion_test ? d1.ptr<float>(0) : nullptr;
  c.depth1_step = occlusion_test ? static_cast<int>(d1.step1()) : 0;
  c.width1 = d1.cols;
  c.height1 = d1.rows;
  c.threshold = static_cast<float>(threshold);
  return c;
}

// The coefficients of row y: the values at x = 0.
void SetRow(const PosedProjection& p, int y, RowCoefficients* c) {
  for (int i = 0; i < 3; ++i) {
    c->ray0[i] = p.ray0_from_pixel(i, 1) * y + p.ray0_from_pixel(i, 2);
    c->point0[i] = p.point_from_pixel(i, 1) * y + p.point_from_pixel(i, 2);
    c->pixel0[i] = p.pixel1_from_pixel0(i, 1) * y + p.pixel1_from_pixel0(i, 2);
  }
  c->y = y;
}

}  // namespace

DepthToFlowResult DepthPoseToFlow(const Camera& camera0,
                                  const cv::Mat& depth0,
                                  const Camera& camera1,
                                  const Rigid3d& cam1_from_cam0,
                                  DepthKind kind,
                                  const cv::Mat& depth1,
                                  const DepthToFlowOptions& options) {
  return internal::DepthPoseToFlowAtKernelLevel(
      internal::WidestDepthFlowKernelLevel(),
      camera0,
      depth0,
      camera1,
      cam1_from_cam0,
      kind,
      depth1,
      options);
}

namespace internal {

DepthToFlowResult DepthPoseToFlowAtKernelLevel(
    int max_level,
    const Camera& camera0,
    const cv::Mat& depth0,
    const Camera& camera1,
    const Rigid3d& cam1_from_cam0,
    DepthKind kind,
    const cv::Mat& depth1,
    const DepthToFlowOptions& options) {
  CheckPosedPair(camera0, camera1, cam1_from_cam0);
  cv::Mat d1;
  const cv::Mat d0 =
      CheckedDepthMaps(camera0, depth0, camera1, depth1, options, &d1);

  const PosedProjection projection =
      MakePosedProjection(camera0, camera1, cam1_from_cam0);
  const depth_flow_rows::RowKernel row_kernel =
      depth_flow_rows::SelectRowKernel(
          ChooseGeometry(projection, kind == DepthKind::kPlanarZ), !d1.empty());
  const RowCoefficients constant = ConstantCoefficients(
      projection, camera1, d1, options.occlusion_threshold);
  const int level = std::clamp(
      max_level, kScalarDepthFlowKernel, WidestDepthFlowKernelLevel());

  DepthToFlowResult result;
  result.flow.flow.create(d0.size(), CV_32FC2);
  result.flow.valid.create(d0.size(), CV_8UC1);
  result.status.create(d0.size(), CV_8UC1);
  tbb::parallel_for(tbb::blocked_range<int>(0, d0.rows, kRowGrain),
                    [&](const tbb::blocked_range<int>& rows) {
                      RowCoefficients c = constant;
                      for (int y = rows.begin(); y < rows.end(); ++y) {
                        SetRow(projection, y, &c);
                        row_kernel(d0.ptr<float>(y),
                                   d0.cols,
                                   c,
                                   level,
                                   result.flow.flow.ptr<float>(y),
                                   result.flow.valid.ptr<uint8_t>(y),
                                   result.status.ptr<uint8_t>(y));
                      }
                    });
  return result;
}

}  // namespace internal

cv::Mat DistanceToPlanarDepth(const Camera& camera, const cv::Mat& distance) {
  CheckCamera(camera);
  const cv::Mat r = SingleChannelAsFloat32(distance, "distance");
  PANCONVERT_CHECK_MSG(r.cols == Width(camera) && r.rows == Height(camera),
                       "distance map is "
                           << r.cols << "x" << r.rows << " but the camera is "
                           << Width(camera) << "x" << Height(camera));
  const Matrix3d ray_from_pixel = RayFromPixelMatrix(camera);
  cv::Mat z(r.size(), CV_32FC1);
  tbb::parallel_for(tbb::blocked_range<int>(0, r.rows, kRowGrain),
                    [&](const tbb::blocked_range<int>& rows) {
                      for (int y = rows.begin(); y < rows.end(); ++y) {
                        const RowLinear ray(ray_from_pixel, y);
                        DistanceToPlanarRow(r.ptr<float>(y),
                                            z.ptr<float>(y),
                                            r.cols,
                                            ray.base.data(),
                                            ray.dx.data());
                      }
                    });
  return z;
}

FlowToDepthResult FlowPoseToDepth(const cv::Mat& flow,
                                  const cv::Mat& valid,
                                  const Camera& camera0,
                                  const Camera& camera1,
                                  const Rigid3d& cam1_from_cam0,
                                  const FlowToDepthOptions& options) {
  CheckPosedPair(camera0, camera1, cam1_from_cam0);
  PANCONVERT_CHECK_MSG(!flow.empty() && flow.type() == CV_32FC2,
                       "flow must be a non-empty CV_32FC2 matrix");
  PANCONVERT_CHECK_MSG(
      flow.cols == Width(camera0) && flow.rows == Height(camera0),
      "flow is " << flow.cols << "x" << flow.rows << " but camera 0 is "
                 << Width(camera0) << "x" << Height(camera0));
  PANCONVERT_CHECK_MSG(
      valid.empty() || (valid.type() == CV_8UC1 && valid.size() == flow.size()),
      "valid mask must be empty or a CV_8UC1 matrix of the flow's size");
  PANCONVERT_CHECK_MSG(options.min_parallax_factor >= 0.0,
                       "min_parallax_factor must be >= 0");

  const Matrix3d ray0_from_pixel = RayFromPixelMatrix(camera0);
  // g = H p / (A0 p).z with H = B1 R A0 (paper eq. 7: K1 R K0^-1 for pinholes).
  const Matrix3d homography =
      PixelFromRayMatrix(camera1) * cam1_from_cam0.rotation * ray0_from_pixel;
  const Vector3d b = PixelFromRayMatrix(camera1) * cam1_from_cam0.translation;
  const double min_norm2 = options.min_parallax_factor * FocalLengthX(camera0);

  FlowToDepthResult result{cv::Mat(flow.size(), CV_32FC1),
                           cv::Mat(flow.size(), CV_8UC1)};
  tbb::parallel_for(
      tbb::blocked_range<int>(0, flow.rows, kRowGrain),
      [&](const tbb::blocked_range<int>& rows) {
        for (int y = rows.begin(); y < rows.end(); ++y) {
          const RowLinear ray0(ray0_from_pixel, y);
          const RowLinear h(homography, y);
          const cv::Vec2f* flow_row = flow.ptr<cv::Vec2f>(y);
          const uint8_t* valid_in =
              valid.empty() ? nullptr : valid.ptr<uint8_t>(y);
          float* depth_row = result.depth.ptr<float>(y);
          uint8_t* valid_row = result.valid.ptr<uint8_t>(y);
          for (int x = 0; x < flow.cols; ++x) {
            double z = 0.0;
            bool ok = valid_in == nullptr || valid_in[x] != 0;
            if (ok) {
              const double x1 = x + static_cast<double>(flow_row[x][0]);
              const double y1 = y + static_cast<double>(flow_row[x][1]);
              const Vector3d g = h.At(x) / ray0.At(x).z();
              const double a_u = x1 * g.z() - g.x();
              const double a_v = y1 * g.z() - g.y();
              const double b_u = b.x() - x1 * b.z();
              const double b_v = b.y() - y1 * b.z();
              const double norm2 = a_u * a_u + a_v * a_v;
              z = (a_u * b_u + a_v * b_v) / norm2;
              ok = norm2 > min_norm2 && std::isfinite(z) && z > 0.0;
            }
            depth_row[x] = ok ? static_cast<float>(z) : 0.0f;
            valid_row[x] = ok ? kValid : kInvalid;
          }
        }
      });
  return result;
}

}  // namespace panconvert
