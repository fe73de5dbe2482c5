#include "core/depth_flow.h"

#include "core/check.h"
#include "core/float_image.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>
#include <limits>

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

// Value of the target depth map closest to `predicted` among the up to four
// pixels around (x, y) with finite positive depth; NaN when there is none.
inline float ClosestTargetDepth(const cv::Mat& depth1,
                                double x,
                                double y,
                                double predicted) {
  const int x0 = static_cast<int>(std::floor(x));
  const int y0 = static_cast<int>(std::floor(y));
  float best = std::numeric_limits<float>::quiet_NaN();
  double best_gap = std::numeric_limits<double>::infinity();
  for (int yy = y0; yy <= y0 + 1 && yy < depth1.rows; ++yy) {
    const float* row = depth1.ptr<float>(yy);
    for (int xx = x0; xx <= x0 + 1 && xx < depth1.cols; ++xx) {
      const float value = row[xx];
      if (!(value > 0.0f) || !std::isfinite(value)) continue;
      const double gap = std::abs(value - predicted);
      if (gap < best_gap) {
        best_gap = gap;
        best = value;
      }
    }
  }
  return best;
}

}  // namespace

DepthToFlowResult DepthPoseToFlow(const Camera& camera0,
                                  const cv::Mat& depth0,
                                  const Camera& camera1,
                                  const Rigid3d& cam1_from_cam0,
                                  DepthKind kind,
                                  const cv::Mat& depth1,
                                  const DepthToFlowOptions& options) {
  CheckCamera(camera0);
  CheckCamera(camera1);
  CheckRotation(cam1_from_cam0.rotation);
  PANCONVERT_CHECK_MSG(cam1_from_cam0.translation.allFinite(),
                       "cam1_from_cam0 translation is not finite");
  const cv::Mat d0 = SingleChannelAsFloat32(depth0, "depth0");
  PANCONVERT_CHECK_MSG(d0.cols == Width(camera0) && d0.rows == Height(camera0),
                       "depth0 is " << d0.cols << "x" << d0.rows
                                    << " but camera 0 is " << Width(camera0)
                                    << "x" << Height(camera0));
  cv::Mat d1;
  if (!depth1.empty()) {
    d1 = SingleChannelAsFloat32(depth1, "depth1");
    PANCONVERT_CHECK_MSG(
        d1.cols == Width(camera1) && d1.rows == Height(camera1),
        "depth1 is " << d1.cols << "x" << d1.rows << " but camera 1 is "
                     << Width(camera1) << "x" << Height(camera1));
  }
  PANCONVERT_CHECK_MSG(
      options.occlusion_threshold >= 0.0,
      "occlusion_threshold must be >= 0, got " << options.occlusion_threshold);

  const Matrix3d ray0_from_pixel = RayFromPixelMatrix(camera0);
  // X1 = s * (R ray0) + t with s the per-pixel scale of ray0.
  const Matrix3d rotated_ray_from_pixel =
      cam1_from_cam0.rotation * ray0_from_pixel;
  const Vector3d t = cam1_from_cam0.translation;
  const Matrix3d pixel1_from_ray = PixelFromRayMatrix(camera1);
  const int width1 = Width(camera1);
  const int height1 = Height(camera1);
  const bool planar = kind == DepthKind::kPlanarZ;
  const bool occlusion_test = !d1.empty();
  const double threshold = options.occlusion_threshold;

  DepthToFlowResult result;
  result.flow.flow.create(d0.size(), CV_32FC2);
  result.flow.valid.create(d0.size(), CV_8UC1);
  result.status.create(d0.size(), CV_8UC1);

  tbb::parallel_for(
      tbb::blocked_range<int>(0, d0.rows, kRowGrain),
      [&](const tbb::blocked_range<int>& rows) {
        for (int y = rows.begin(); y < rows.end(); ++y) {
          const RowLinear ray0(ray0_from_pixel, y);
          const RowLinear rotated(rotated_ray_from_pixel, y);
          const float* depth_row = d0.ptr<float>(y);
          cv::Vec2f* flow_row = result.flow.flow.ptr<cv::Vec2f>(y);
          uint8_t* valid_row = result.flow.valid.ptr<uint8_t>(y);
          uint8_t* status_row = result.status.ptr<uint8_t>(y);
          for (int x = 0; x < d0.cols; ++x) {
            const double depth = depth_row[x];
            auto status = CorrespondenceStatus::kValid;
            double u = 0.0;
            double v = 0.0;
            const Vector3d ray = ray0.At(x);
            const double ray_scale = planar ? ray.z() : ray.norm();
            if (!(depth > 0.0) || !std::isfinite(depth) || !(ray_scale > 0.0)) {
              status = CorrespondenceStatus::kNoDepth;
            } else {
              const Vector3d point1 = (depth / ray_scale) * rotated.At(x) + t;
              const Vector3d h = pixel1_from_ray * point1;
              if (!(point1.z() > 0.0) || !(h.z() > 0.0)) {
                status = CorrespondenceStatus::kBehindTarget;
              } else {
                const double x1 = h.x() / h.z();
                const double y1 = h.y() / h.z();
                if (!InView(width1, height1, x1, y1)) {
                  status = CorrespondenceStatus::kOutOfView;
                } else {
                  if (occlusion_test) {
                    const double predicted =
                        planar ? point1.z() : point1.norm();
                    const float map = ClosestTargetDepth(d1, x1, y1, predicted);
                    // NaN (no valid target depth) fails the comparison too.
                    if (!(std::abs(map - predicted) <= threshold * map)) {
                      status = CorrespondenceStatus::kOccluded;
                    }
                  }
                  u = x1 - x;
                  v = y1 - y;
                }
              }
            }
            const bool ok = status == CorrespondenceStatus::kValid;
            flow_row[x] =
                ok ? cv::Vec2f(static_cast<float>(u), static_cast<float>(v))
                   : cv::Vec2f(0.0f, 0.0f);
            valid_row[x] = ok ? kValid : kInvalid;
            status_row[x] = static_cast<uint8_t>(status);
          }
        }
      });
  return result;
}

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
                        const float* src = r.ptr<float>(y);
                        float* dst = z.ptr<float>(y);
                        for (int x = 0; x < r.cols; ++x) {
                          const Vector3d d = ray.At(x);
                          dst[x] =
                              static_cast<float>(src[x] * (d.z() / d.norm()));
                        }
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
  CheckCamera(camera0);
  CheckCamera(camera1);
  PANCONVERT_CHECK_MSG(!flow.empty() && flow.type() == CV_32FC2,
                       "flow must be a non-empty CV_32FC2 matrix");
  PANCONVERT_CHECK_MSG(
      flow.cols == Width(camera0) && flow.rows == Height(camera0),
      "flow is " << flow.cols << "x" << flow.rows << " but camera 0 is "
                 << Width(camera0) << "x" << Height(camera0));
  PANCONVERT_CHECK_MSG(
      valid.empty() || (valid.type() == CV_8UC1 && valid.size() == flow.size()),
      "valid mask must be empty or a CV_8UC1 matrix of the flow's size");
  CheckRotation(cam1_from_cam0.rotation);
  PANCONVERT_CHECK_MSG(cam1_from_cam0.translation.allFinite(),
                       "cam1_from_cam0 translation is not finite");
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
