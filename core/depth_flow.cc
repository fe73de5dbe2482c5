#include "core/depth_flow.h"

#include "core/check.h"
#include "core/float_image.h"

#include <tbb/blocked_range.h>
#if defined(__x86_64__)
#include <immintrin.h>
#endif
#include <tbb/parallel_for.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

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

// Dense kernels are compiled twice on x86-64, for AVX2 and for the baseline,
// and the loader picks one (GCC/Clang function multiversioning). Only
// additions, multiplications, divisions and square roots are used and the
// build does not contract them into FMAs (ISO mode), so both clones give
// bit-identical results. Sanitizer builds skip the ifunc machinery.
#if defined(__x86_64__) && !defined(__SANITIZE_ADDRESS__) && \
    !defined(__clang_analyzer__)
#if defined(__has_feature)
#if !__has_feature(address_sanitizer)
#define PANCONVERT_TARGET_CLONES \
  __attribute__((target_clones("avx2", "default")))
#endif
#else
#define PANCONVERT_TARGET_CLONES \
  __attribute__((target_clones("avx2", "default")))
#endif
#endif
#ifndef PANCONVERT_TARGET_CLONES
#define PANCONVERT_TARGET_CLONES
#endif

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define PANCONVERT_HAVE_AVX2_KERNELS 1
#endif

std::atomic<bool> force_scalar_kernels{false};

static_assert(static_cast<int>(CorrespondenceStatus::kNoDepth) == 1 &&
                  static_cast<int>(CorrespondenceStatus::kBehindTarget) == 2 &&
                  static_cast<int>(CorrespondenceStatus::kOutOfView) == 3,
              "ProjectRowBody writes these codes");

// Coefficients of the row pass: every quantity q is linear along a row,
// q(x) = q0 + x * q1 (the ray of camera 0, X1 = s R ray + t, and the
// homogeneous pixel h = s B R ray + B t of camera 1).
struct ProjectionRow {
  double ray0[3], ray1[3];      // ray of camera 0 (OpenCV frame)
  double point0[3], point1[3];  // R ray
  double pixel0[3], pixel1[3];  // B R ray
  double t[3];                  // translation of cam1_from_cam0
  double b[3];                  // B t
  double x_max, y_max;          // in-view bounds of img1
};

// Pass 1 of DepthPoseToFlow over one row, branch-free so that it vectorises:
// target position, predicted target depth value and a status code (as a
// double: kNoDepth, kBehindTarget, kOutOfView, or kValid for a candidate of
// the occlusion test). The first failing test decides the code.
template <bool kPlanar>
inline __attribute__((always_inline)) void ProjectRowBody(
    const float* __restrict depth,
    int width,
    const ProjectionRow& c,
    double* __restrict x1_out,
    double* __restrict y1_out,
    double* __restrict predicted_out,
    double* __restrict code_out) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  for (int x = 0; x < width; ++x) {
    const double xd = x;
    const double d = depth[x];
    const double rz = c.ray0[2] + xd * c.ray1[2];
    double scale = rz;
    if constexpr (!kPlanar) {
      const double rx = c.ray0[0] + xd * c.ray1[0];
      const double ry = c.ray0[1] + xd * c.ray1[1];
      scale = std::sqrt(rx * rx + ry * ry + rz * rz);
    }
    const bool has_depth = (d > 0.0) & (d < kInf) & (scale > 0.0);
    const double s = d / scale;
    const double z1 = s * (c.point0[2] + xd * c.point1[2]) + c.t[2];
    const double hx = s * (c.pixel0[0] + xd * c.pixel1[0]) + c.b[0];
    const double hy = s * (c.pixel0[1] + xd * c.pixel1[1]) + c.b[1];
    const double hz = s * (c.pixel0[2] + xd * c.pixel1[2]) + c.b[2];
    double predicted = z1;
    if constexpr (!kPlanar) {
      const double px = s * (c.point0[0] + xd * c.point1[0]) + c.t[0];
      const double py = s * (c.point0[1] + xd * c.point1[1]) + c.t[1];
      predicted = std::sqrt(px * px + py * py + z1 * z1);
    }
    const bool in_front = (z1 > 0.0) & (hz > 0.0);
    const double x1 = hx / hz;
    const double y1 = hy / hz;
    const bool in_view =
        (x1 >= 0.0) & (y1 >= 0.0) & (x1 <= c.x_max) & (y1 <= c.y_max);
    double code = in_view ? 0.0 : 3.0;
    code = in_front ? code : 2.0;
    code = has_depth ? code : 1.0;
    x1_out[x] = x1;
    y1_out[x] = y1;
    predicted_out[x] = predicted;
    code_out[x] = code;
  }
}

PANCONVERT_TARGET_CLONES void ProjectRowPlanar(const float* depth,
                                               int width,
                                               const ProjectionRow& c,
                                               double* x1,
                                               double* y1,
                                               double* predicted,
                                               double* code) {
  ProjectRowBody<true>(depth, width, c, x1, y1, predicted, code);
}

PANCONVERT_TARGET_CLONES void ProjectRowDistance(const float* depth,
                                                 int width,
                                                 const ProjectionRow& c,
                                                 double* x1,
                                                 double* y1,
                                                 double* predicted,
                                                 double* code) {
  ProjectRowBody<false>(depth, width, c, x1, y1, predicted, code);
}

// Pass 2 of DepthPoseToFlow over one row: the occlusion test of every
// candidate (code 0), written to code_out. Among the up to four pixels of img1
// around the in-view target (x1, y1) with finite positive depth, the value
// closest to the predicted one decides; no usable neighbour means occluded. At
// the last column / row the missing neighbour is replaced by a repeat, which
// never changes the closest value. Branch-free so that the gathers vectorise.
void OcclusionRowScalar(const float* __restrict depth1,
                        int depth1_step,
                        int width1,
                        int height1,
                        double threshold,
                        int begin,
                        int end,
                        const double* __restrict x1,
                        const double* __restrict y1,
                        const double* __restrict predicted,
                        const double* __restrict code,
                        double* __restrict code_out) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  constexpr double kOccluded =
      static_cast<double>(CorrespondenceStatus::kOccluded);
  for (int x = begin; x < end; ++x) {
    const double code_in = code[x];
    const double x_in = x1[x];
    const double y_in = y1[x];
    const bool candidate = code_in == 0.0;
    // Non-candidates may hold NaN or huge positions: clamp before the cast.
    const double xc = candidate ? x_in : 0.0;
    const double yc = candidate ? y_in : 0.0;
    const int xi = static_cast<int>(xc);  // xc >= 0: truncation is floor
    const int yi = static_cast<int>(yc);
    const int dx = static_cast<int>(xi + 1 < width1);
    const int dy = static_cast<int>(yi + 1 < height1) * depth1_step;
    const int i00 = yi * depth1_step + xi;
    const double z = predicted[x];
    const double v00 = depth1[i00];
    const double v01 = depth1[i00 + dx];
    const double v10 = depth1[i00 + dy];
    const double v11 = depth1[i00 + dy + dx];
    const double d00 = std::fabs(v00 - z);
    const double g00 = (v00 > 0.0) & (v00 < kInf) ? d00 : kInf;
    const double d01 = std::fabs(v01 - z);
    const double g01 = (v01 > 0.0) & (v01 < kInf) ? d01 : kInf;
    const double d10 = std::fabs(v10 - z);
    const double g10 = (v10 > 0.0) & (v10 < kInf) ? d10 : kInf;
    const double d11 = std::fabs(v11 - z);
    const double g11 = (v11 > 0.0) & (v11 < kInf) ? d11 : kInf;
    // Every arithmetic operation above is unconditional (only selects depend
    // on data), so the loop if-converts without speculating FP operations.
    // Closest of the four, first one on ties (strict <).
    const bool a = g01 < g00;
    const double ga = a ? g01 : g00;
    const double va = a ? v01 : v00;
    const bool b = g11 < g10;
    const double gb = b ? g11 : g10;
    const double vb = b ? v11 : v10;
    const bool c = gb < ga;
    const double best_gap = c ? gb : ga;
    const double best = c ? vb : va;
    // best_gap == inf: no usable neighbour.
    const bool visible = (best_gap < kInf) & (best_gap <= threshold * best);
    code_out[x] = candidate & !visible ? kOccluded : code_in;
  }
}

#ifdef PANCONVERT_HAVE_AVX2_KERNELS
// |v - z| where v is a usable target depth (finite, > 0), +inf elsewhere.
__attribute__((target("avx2"))) inline __m256d GapAvx2(__m256d v, __m256d z) {
  const __m256d zero = _mm256_setzero_pd();
  const __m256d inf = _mm256_set1_pd(std::numeric_limits<double>::infinity());
  const __m256d abs_mask =
      _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffffLL));
  const __m256d d = _mm256_and_pd(_mm256_sub_pd(v, z), abs_mask);
  const __m256d usable = _mm256_and_pd(_mm256_cmp_pd(v, zero, _CMP_GT_OQ),
                                       _mm256_cmp_pd(v, inf, _CMP_LT_OQ));
  return _mm256_blendv_pd(inf, d, usable);
}

// OcclusionRowScalar for four pixels at a time with AVX2 gathers; the same
// operations in the same order, so the result is bit-identical.
__attribute__((target("avx2"))) int OcclusionRowAvx2(
    const float* __restrict depth1,
    int depth1_step,
    int width1,
    int height1,
    double threshold,
    int width,
    int y,
    const double* __restrict x1,
    const double* __restrict y1,
    const double* __restrict predicted,
    const double* __restrict code,
    double* __restrict code_out,
    float* __restrict flow,
    uint8_t* __restrict valid,
    uint8_t* __restrict status) {
  const __m256d row = _mm256_set1_pd(y);
  const __m256d lane = _mm256_set_pd(3.0, 2.0, 1.0, 0.0);
  const __m256d zero = _mm256_setzero_pd();
  const __m256d inf = _mm256_set1_pd(std::numeric_limits<double>::infinity());
  const __m256d occluded =
      _mm256_set1_pd(static_cast<double>(CorrespondenceStatus::kOccluded));
  const __m256d thr = _mm256_set1_pd(threshold);
  const __m128i one = _mm_set1_epi32(1);
  const __m128i w1 = _mm_set1_epi32(width1);
  const __m128i h1 = _mm_set1_epi32(height1);
  const __m128i step = _mm_set1_epi32(depth1_step);
  int x = 0;
  for (; x + 4 <= width; x += 4) {
    const __m256d code_in = _mm256_loadu_pd(code + x);
    const __m256d candidate = _mm256_cmp_pd(code_in, zero, _CMP_EQ_OQ);
    const __m256d xc = _mm256_and_pd(candidate, _mm256_loadu_pd(x1 + x));
    const __m256d yc = _mm256_and_pd(candidate, _mm256_loadu_pd(y1 + x));
    const __m128i xi = _mm256_cvttpd_epi32(xc);
    const __m128i yi = _mm256_cvttpd_epi32(yc);
    const __m128i dx =
        _mm_and_si128(_mm_cmpgt_epi32(w1, _mm_add_epi32(xi, one)), one);
    const __m128i dy =
        _mm_and_si128(_mm_cmpgt_epi32(h1, _mm_add_epi32(yi, one)), step);
    const __m128i i00 = _mm_add_epi32(_mm_mullo_epi32(yi, step), xi);
    const __m128i i01 = _mm_add_epi32(i00, dx);
    const __m128i i10 = _mm_add_epi32(i00, dy);
    const __m128i i11 = _mm_add_epi32(i10, dx);
    const __m256d v00 = _mm256_cvtps_pd(_mm_i32gather_ps(depth1, i00, 4));
    const __m256d v01 = _mm256_cvtps_pd(_mm_i32gather_ps(depth1, i01, 4));
    const __m256d v10 = _mm256_cvtps_pd(_mm_i32gather_ps(depth1, i10, 4));
    const __m256d v11 = _mm256_cvtps_pd(_mm_i32gather_ps(depth1, i11, 4));
    const __m256d z = _mm256_loadu_pd(predicted + x);
    const __m256d g00 = GapAvx2(v00, z), g01 = GapAvx2(v01, z),
                  g10 = GapAvx2(v10, z), g11 = GapAvx2(v11, z);
    const __m256d a = _mm256_cmp_pd(g01, g00, _CMP_LT_OQ);
    const __m256d ga = _mm256_blendv_pd(g00, g01, a);
    const __m256d va = _mm256_blendv_pd(v00, v01, a);
    const __m256d b = _mm256_cmp_pd(g11, g10, _CMP_LT_OQ);
    const __m256d gb = _mm256_blendv_pd(g10, g11, b);
    const __m256d vb = _mm256_blendv_pd(v10, v11, b);
    const __m256d c = _mm256_cmp_pd(gb, ga, _CMP_LT_OQ);
    const __m256d best_gap = _mm256_blendv_pd(ga, gb, c);
    const __m256d best = _mm256_blendv_pd(va, vb, c);
    const __m256d visible = _mm256_and_pd(
        _mm256_cmp_pd(best_gap, inf, _CMP_LT_OQ),
        _mm256_cmp_pd(best_gap, _mm256_mul_pd(thr, best), _CMP_LE_OQ));
    const __m256d hidden = _mm256_andnot_pd(visible, candidate);
    const __m256d final_code = _mm256_blendv_pd(code_in, occluded, hidden);
    _mm256_storeu_pd(code_out + x, final_code);
    // Outputs of the four pixels, as WriteFlowRow computes them.
    const __m256d ok = _mm256_cmp_pd(final_code, zero, _CMP_EQ_OQ);
    const __m256d column = _mm256_add_pd(_mm256_set1_pd(x), lane);
    const __m128 u = _mm256_cvtpd_ps(
        _mm256_and_pd(ok, _mm256_sub_pd(_mm256_loadu_pd(x1 + x), column)));
    const __m128 v = _mm256_cvtpd_ps(
        _mm256_and_pd(ok, _mm256_sub_pd(_mm256_loadu_pd(y1 + x), row)));
    _mm_storeu_ps(flow + 2 * x, _mm_unpacklo_ps(u, v));
    _mm_storeu_ps(flow + 2 * x + 4, _mm_unpackhi_ps(u, v));
    const __m128i codes = _mm256_cvttpd_epi32(final_code);
    const __m128i code_bytes =
        _mm_packus_epi16(_mm_packus_epi32(codes, codes), _mm_setzero_si128());
    const __m128i valid_bytes = _mm_cmpeq_epi8(code_bytes, _mm_setzero_si128());
    const int status4 = _mm_cvtsi128_si32(code_bytes);
    const int valid4 = _mm_cvtsi128_si32(valid_bytes);
    std::memcpy(status + x, &status4, 4);
    std::memcpy(valid + x, &valid4, 4);
  }
  OcclusionRowScalar(depth1,
                     depth1_step,
                     width1,
                     height1,
                     threshold,
                     x,
                     width,
                     x1,
                     y1,
                     predicted,
                     code,
                     code_out);
  return x;
}
#endif

// Last pass of DepthPoseToFlow over one row: flow (u, v) = (x1 - x, y1 - y)
// where the code is kValid, (0, 0) elsewhere; the mask; the status map.
PANCONVERT_TARGET_CLONES void WriteFlowRow(int begin,
                                           int width,
                                           int y,
                                           const double* __restrict x1,
                                           const double* __restrict y1,
                                           const double* __restrict code,
                                           float* __restrict flow,
                                           uint8_t* __restrict valid,
                                           uint8_t* __restrict status) {
  const double yd = y;
  for (int x = begin; x < width; ++x) {
    const bool ok = code[x] == 0.0;
    const float u = static_cast<float>(x1[x] - x);
    const float v = static_cast<float>(y1[x] - yd);
    flow[2 * x] = ok ? u : 0.0f;
    flow[2 * x + 1] = ok ? v : 0.0f;
    valid[x] = ok ? kValid : kInvalid;
    status[x] = static_cast<uint8_t>(static_cast<int>(code[x]));
  }
}

// Runs the AVX2 kernel where the processor has it (and the build is not
// instrumented), the scalar one elsewhere. Every pixel gets its final code in
// code_out; the AVX2 kernel also writes the outputs of the leading pixels it
// handled and returns how many they are (the scalar kernel: 0).
int OcclusionRow(const float* depth1,
                 int depth1_step,
                 int width1,
                 int height1,
                 double threshold,
                 int width,
                 int y,
                 const double* x1,
                 const double* y1,
                 const double* predicted,
                 const double* code,
                 double* code_out,
                 float* flow,
                 uint8_t* valid,
                 uint8_t* status) {
#if defined(PANCONVERT_HAVE_AVX2_KERNELS) && !defined(__SANITIZE_ADDRESS__)
  static const bool has_avx2 = __builtin_cpu_supports("avx2");
  if (has_avx2 && !force_scalar_kernels.load(std::memory_order_relaxed)) {
    return OcclusionRowAvx2(depth1,
                            depth1_step,
                            width1,
                            height1,
                            threshold,
                            width,
                            y,
                            x1,
                            y1,
                            predicted,
                            code,
                            code_out,
                            flow,
                            valid,
                            status);
  }
#else
  (void)y;
  (void)flow;
  (void)valid;
  (void)status;
#endif
  OcclusionRowScalar(depth1,
                     depth1_step,
                     width1,
                     height1,
                     threshold,
                     0,
                     width,
                     x1,
                     y1,
                     predicted,
                     code,
                     code_out);
  return 0;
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

}  // namespace

DepthToFlowResult DepthPoseToFlow(const Camera& camera0,
                                  const cv::Mat& depth0,
                                  const Camera& camera1,
                                  const Rigid3d& cam1_from_cam0,
                                  DepthKind kind,
                                  const cv::Mat& depth1,
                                  const DepthToFlowOptions& options) {
  CheckPosedPair(camera0, camera1, cam1_from_cam0);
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
  // X1 = s * (R ray0) + t with s the per-pixel scale of ray0, and the
  // homogeneous target pixel h = B X1 = s * (B R ray0) + B t.
  const Matrix3d point_from_pixel = cam1_from_cam0.rotation * ray0_from_pixel;
  const Matrix3d pixel1_from_ray = PixelFromRayMatrix(camera1);
  const Matrix3d pixel1_from_pixel0 = pixel1_from_ray * point_from_pixel;
  const Vector3d t = cam1_from_cam0.translation;
  const Vector3d b = pixel1_from_ray * t;
  const bool planar = kind == DepthKind::kPlanarZ;
  const bool occlusion_test = !d1.empty();
  const double threshold = options.occlusion_threshold;

  DepthToFlowResult result;
  result.flow.flow.create(d0.size(), CV_32FC2);
  result.flow.valid.create(d0.size(), CV_8UC1);
  result.status.create(d0.size(), CV_8UC1);

  const int width = d0.cols;
  tbb::parallel_for(
      tbb::blocked_range<int>(0, d0.rows, kRowGrain),
      [&](const tbb::blocked_range<int>& rows) {
        std::vector<double> scratch(5 * static_cast<size_t>(width));
        double* x1 = scratch.data();
        double* y1 = x1 + width;
        double* predicted = y1 + width;
        double* code = predicted + width;
        double* final_code = code + width;
        for (int y = rows.begin(); y < rows.end(); ++y) {
          ProjectionRow c;
          for (int i = 0; i < 3; ++i) {
            c.ray0[i] = ray0_from_pixel(i, 1) * y + ray0_from_pixel(i, 2);
            c.ray1[i] = ray0_from_pixel(i, 0);
            c.point0[i] = point_from_pixel(i, 1) * y + point_from_pixel(i, 2);
            c.point1[i] = point_from_pixel(i, 0);
            c.pixel0[i] =
                pixel1_from_pixel0(i, 1) * y + pixel1_from_pixel0(i, 2);
            c.pixel1[i] = pixel1_from_pixel0(i, 0);
            c.t[i] = t[i];
            c.b[i] = b[i];
          }
          c.x_max = Width(camera1) - 1.0;
          c.y_max = Height(camera1) - 1.0;
          const float* depth_row = d0.ptr<float>(y);
          (planar ? ProjectRowPlanar : ProjectRowDistance)(
              depth_row, width, c, x1, y1, predicted, code);

          float* flow_row = result.flow.flow.ptr<float>(y);
          uint8_t* valid_row = result.flow.valid.ptr<uint8_t>(y);
          uint8_t* status_row = result.status.ptr<uint8_t>(y);
          int written = 0;
          if (occlusion_test) {
            written = OcclusionRow(d1.ptr<float>(0),
                                   static_cast<int>(d1.step1()),
                                   d1.cols,
                                   d1.rows,
                                   threshold,
                                   width,
                                   y,
                                   x1,
                                   y1,
                                   predicted,
                                   code,
                                   final_code,
                                   flow_row,
                                   valid_row,
                                   status_row);
            std::swap(code, final_code);
          }
          WriteFlowRow(
              written, width, y, x1, y1, code, flow_row, valid_row, status_row);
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

namespace internal {

void ForceScalarKernelsForTesting(bool force) {
  force_scalar_kernels.store(force, std::memory_order_relaxed);
}

}  // namespace internal

}  // namespace panconvert
