#include "core/depth_flow_rows.h"

#include "core/depth_flow.h"
#include "core/depth_flow_levels.h"

#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include <algorithm>
#include <cmath>
#include <limits>

namespace panconvert {
namespace depth_flow_rows {
namespace {

// The vector row kernels (AVX2, AVX-512) run on x86-64 processors that have
// those instruction sets, except in sanitizer builds (which run the scalar
// twin, so that it stays tested).
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && \
    !defined(__SANITIZE_ADDRESS__) && !defined(__clang_analyzer__)
#if defined(__has_feature)
#if !__has_feature(address_sanitizer)
#define PANCONVERT_HAVE_AVX2_KERNELS 1
#endif
#else
#define PANCONVERT_HAVE_AVX2_KERNELS 1
#endif
#endif

static_assert(static_cast<int>(CorrespondenceStatus::kNoDepth) == 1 &&
                  static_cast<int>(CorrespondenceStatus::kBehindTarget) == 2 &&
                  static_cast<int>(CorrespondenceStatus::kOutOfView) == 3 &&
                  static_cast<int>(CorrespondenceStatus::kOccluded) == 4,
              "the row kernels write these codes");

// The row kernel, one pixel at a time: the portable twin of RowAvx2 and
// RowAvx512, which perform the same IEEE operations in the same order, so
// that all give identical bytes (this file is compiled with
// -ffp-contract=off: no fused multiply-adds).
//
// With s = d / scale the per-pixel scale of ray0 (ray0.z for planar depth,
// |ray0| for ray distance), X1 = s R ray0 + t and h = B X1. Multiplying by
// scale gives the division-free n = d * (R ray0) + scale * t = scale * X1 and
// nh = scale * h, and one reciprocal q = 1 / (nh.z * scale) gives
// x1 = n_hx * scale * q, y1 = n_hy * scale * q and X1 = n * nh.z * q.
// Codes: the first failing test decides (kNoDepth, kBehindTarget,
// kOutOfView), then the occlusion test of the remaining candidates: among the
// up to four pixels of img1 around (x1, y1) with finite positive depth, the
// value closest to the predicted one (in float32, the precision of the depth
// maps) decides; no usable neighbour means occluded. At the last column / row
// the missing neighbour is replaced by a repeat, which never changes the
// closest value. One body on purpose, as the vector kernels' ProjectAvx512:
// split into inlined steps, GCC schedules the loop's instructions
// differently.
template <bool kPlanar, bool kOcclusion>
void RowScalar(const float* __restrict depth,
               int begin,
               int end,
               const RowCoefficients& c,
               float* __restrict flow,
               uint8_t* __restrict valid,
               uint8_t* __restrict status) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  constexpr float kInfF = std::numeric_limits<float>::infinity();
  for (int x = begin; x < end; ++x) {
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
    const double nz = d * (c.point0[2] + xd * c.point1[2]) + scale * c.t[2];
    const double nhx = d * (c.pixel0[0] + xd * c.pixel1[0]) + scale * c.b[0];
    const double nhy = d * (c.pixel0[1] + xd * c.pixel1[1]) + scale * c.b[1];
    const double nhz = d * (c.pixel0[2] + xd * c.pixel1[2]) + scale * c.b[2];
    const double q = 1.0 / (nhz * scale);
    const double x1 = nhx * scale * q;
    const double y1 = nhy * scale * q;
    double norm = nz;  // planar: the predicted value is X1.z
    if constexpr (!kPlanar) {
      const double nx = d * (c.point0[0] + xd * c.point1[0]) + scale * c.t[0];
      const double ny = d * (c.point0[1] + xd * c.point1[1]) + scale * c.t[1];
      norm = std::sqrt(nx * nx + ny * ny + nz * nz);
    }
    // scale > 0 wherever the code can end up 0, so the signs of n.z and nh.z
    // are those of X1.z and h.z.
    const bool in_front = (nz > 0.0) & (nhz > 0.0);
    const bool in_view =
        (x1 >= 0.0) & (y1 >= 0.0) & (x1 <= c.x_max) & (y1 <= c.y_max);
    int code = in_view ? 0 : 3;
    code = in_front ? code : 2;
    code = has_depth ? code : 1;
    if constexpr (kOcclusion) {
      const float predicted = static_cast<float>(norm * nhz * q);
      const bool candidate = code == 0;
      // Non-candidates may hold NaN or huge positions: clamp before the cast.
      const int xi = static_cast<int>(candidate ? x1 : 0.0);  // floor, >= 0
      const int yi = static_cast<int>(candidate ? y1 : 0.0);
      const int dx = static_cast<int>(xi + 1 < c.width1);
      const int dy = static_cast<int>(yi + 1 < c.height1) * c.depth1_step;
      const float* v = c.depth1 + yi * c.depth1_step + xi;
      const float v00 = v[0], v01 = v[dx], v10 = v[dy], v11 = v[dy + dx];
      const float d00 = std::fabs(v00 - predicted);
      const float g00 = ((v00 > 0.0f) & (v00 < kInfF)) ? d00 : kInfF;
      const float d01 = std::fabs(v01 - predicted);
      const float g01 = ((v01 > 0.0f) & (v01 < kInfF)) ? d01 : kInfF;
      const float d10 = std::fabs(v10 - predicted);
      const float g10 = ((v10 > 0.0f) & (v10 < kInfF)) ? d10 : kInfF;
      const float d11 = std::fabs(v11 - predicted);
      const float g11 = ((v11 > 0.0f) & (v11 < kInfF)) ? d11 : kInfF;
      // Closest of the four, first one on ties (strict <).
      const bool a = g01 < g00;
      const float ga = a ? g01 : g00;
      const float va = a ? v01 : v00;
      const bool b = g11 < g10;
      const float gb = b ? g11 : g10;
      const float vb = b ? v11 : v10;
      const bool closer = gb < ga;
      const float best_gap = closer ? gb : ga;
      const float best = closer ? vb : va;
      // best_gap == inf: no usable neighbour.
      const bool visible =
          (best_gap < kInfF) & (best_gap <= c.threshold * best);
      code = (candidate & !visible) ? 4 : code;
    } else {
      (void)norm;
    }
    const bool ok = code == 0;
    flow[2 * x] = ok ? static_cast<float>(x1 - xd) : 0.0f;
    flow[2 * x + 1] = ok ? static_cast<float>(y1 - c.y) : 0.0f;
    valid[x] = ok ? kValid : kInvalid;
    status[x] = static_cast<uint8_t>(code);
  }
}

#ifdef PANCONVERT_HAVE_AVX2_KERNELS
// GCC 12 warns falsely inside the AVX-512 conversion intrinsics
// (-Wmaybe-uninitialized on their _mm512_undefined_* operand, GCC bug
// 105593).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

// The vector kernels evaluate RowScalar's expressions with the same IEEE
// operations in the same order, on 8 pixels at a time (AVX2: the double
// precision projection in two registers of 4; AVX-512: in one of 8, with mask
// registers for the selects). With the occlusion test a row is handled in
// chunks of kChunk pixels and two passes: pass A projects and stores codes,
// predicted values and the indices of the target-map loads; pass B loads the
// neighbours, tests and writes the outputs. Split this way the load addresses
// come from memory instead of the end of a long dependency chain, so the
// loads of many pixels overlap (measured: 1.5x faster than one pass).
#define PANCONVERT_AVX2 target("avx2"), always_inline
#define PANCONVERT_AVX512 \
  target("avx512f,avx512vl,avx512dq,avx512bw"), always_inline

constexpr int kChunk = 256;  // pixels, a multiple of 8

// Pass A's results for one chunk of a row.
struct alignas(32) ChunkScratch {
  int32_t top[kChunk];     // index of the pair load of the upper neighbours
  int32_t bottom[kChunk];  // same for the lower neighbours
  int32_t right[kChunk];   // 1 where the target has a right neighbour
  int32_t code[kChunk];    // projection code 0, 1, 2 or 3
  float predicted[kChunk];
  float u[kChunk], v[kChunk];  // flow, before masking with the final code
};

// What pass A computes for 8 pixels.
struct Block8 {
  __m256i code;      // 0, 1, 2, 3
  __m256i xi, yi;    // floor of the target position (0 for non-candidates)
  __m256 predicted;  // target depth value to compare with
  __m256 u, v;       // flow
};

// q0[i] + x * q1[i], d * q + scale * k and d * q + k, in RowScalar's order.
__attribute__((PANCONVERT_AVX2)) inline __m256d Linear4(__m256d x,
                                                        const double* q0,
                                                        const double* q1,
                                                        int i) {
  return _mm256_add_pd(_mm256_set1_pd(q0[i]),
                       _mm256_mul_pd(x, _mm256_set1_pd(q1[i])));
}
__attribute__((PANCONVERT_AVX2)) inline __m256d Affine4(__m256d d,
                                                        __m256d q,
                                                        __m256d scale,
                                                        double k) {
  return _mm256_add_pd(_mm256_mul_pd(d, q),
                       _mm256_mul_pd(scale, _mm256_set1_pd(k)));
}
__attribute__((PANCONVERT_AVX2)) inline __m256d AffineUnitScale4(__m256d d,
                                                                 __m256d q,
                                                                 double k) {
  return _mm256_add_pd(_mm256_mul_pd(d, q), _mm256_set1_pd(k));
}
__attribute__((PANCONVERT_AVX512)) inline __m512d Linear8(__m512d x,
                                                          const double* q0,
                                                          const double* q1,
                                                          int i) {
  return _mm512_add_pd(_mm512_set1_pd(q0[i]),
                       _mm512_mul_pd(x, _mm512_set1_pd(q1[i])));
}
__attribute__((PANCONVERT_AVX512)) inline __m512d Affine8(__m512d d,
                                                          __m512d q,
                                                          __m512d scale,
                                                          double k) {
  return _mm512_add_pd(_mm512_mul_pd(d, q),
                       _mm512_mul_pd(scale, _mm512_set1_pd(k)));
}
__attribute__((PANCONVERT_AVX512)) inline __m512d AffineUnitScale8(__m512d d,
                                                                   __m512d q,
                                                                   double k) {
  return _mm512_add_pd(_mm512_mul_pd(d, q), _mm512_set1_pd(k));
}

// RowScalar's projection of the four pixels xd (AVX2): target position,
// predicted value (float32, with kOcclusion) and code (as a double).
template <Geometry kGeometry, bool kOcclusion>
__attribute__((PANCONVERT_AVX2)) inline void Project4(
    const float* __restrict depth,
    __m256d xd,
    const RowCoefficients& c,
    __m256d& x1,
    __m256d& y1,
    __m128& predicted,
    __m256d& code) {
  constexpr bool kPlanar = kGeometry != Geometry::kDistance;
  const __m256d zero = _mm256_setzero_pd();
  const __m256d inf = _mm256_set1_pd(std::numeric_limits<double>::infinity());
  const __m256d d = _mm256_cvtps_pd(_mm_loadu_ps(depth));
  __m256d has_depth = _mm256_and_pd(_mm256_cmp_pd(d, zero, _CMP_GT_OQ),
                                    _mm256_cmp_pd(d, inf, _CMP_LT_OQ));
  __m256d nz, nhz, q;
  if constexpr (kGeometry == Geometry::kPinholePlanar) {
    // scale == 1: d * q + 1 * k == d * q + k, nh.z * 1 == nh.z.
    const __m256d nhx =
        AffineUnitScale4(d, Linear4(xd, c.pixel0, c.pixel1, 0), c.b[0]);
    const __m256d nhy =
        AffineUnitScale4(d, Linear4(xd, c.pixel0, c.pixel1, 1), c.b[1]);
    nhz = AffineUnitScale4(d, Linear4(xd, c.pixel0, c.pixel1, 2), c.b[2]);
    nz = nhz;
    q = _mm256_div_pd(_mm256_set1_pd(1.0), nhz);
    x1 = _mm256_mul_pd(nhx, q);
    y1 = _mm256_mul_pd(nhy, q);
  } else {
    const __m256d rz = Linear4(xd, c.ray0, c.ray1, 2);
    __m256d scale = rz;
    if constexpr (!kPlanar) {
      const __m256d rx = Linear4(xd, c.ray0, c.ray1, 0);
      const __m256d ry = Linear4(xd, c.ray0, c.ray1, 1);
      scale = _mm256_sqrt_pd(_mm256_add_pd(
          _mm256_add_pd(_mm256_mul_pd(rx, rx), _mm256_mul_pd(ry, ry)),
          _mm256_mul_pd(rz, rz)));
    }
    has_depth =
        _mm256_and_pd(has_depth, _mm256_cmp_pd(scale, zero, _CMP_GT_OQ));
    nz = Affine4(d, Linear4(xd, c.point0, c.point1, 2), scale, c.t[2]);
    const __m256d nhx =
        Affine4(d, Linear4(xd, c.pixel0, c.pixel1, 0), scale, c.b[0]);
    const __m256d nhy =
        Affine4(d, Linear4(xd, c.pixel0, c.pixel1, 1), scale, c.b[1]);
    nhz = Affine4(d, Linear4(xd, c.pixel0, c.pixel1, 2), scale, c.b[2]);
    q = _mm256_div_pd(_mm256_set1_pd(1.0), _mm256_mul_pd(nhz, scale));
    x1 = _mm256_mul_pd(_mm256_mul_pd(nhx, scale), q);
    y1 = _mm256_mul_pd(_mm256_mul_pd(nhy, scale), q);
    if constexpr (kOcclusion && !kPlanar) {
      const __m256d nx =
          Affine4(d, Linear4(xd, c.point0, c.point1, 0), scale, c.t[0]);
      const __m256d ny =
          Affine4(d, Linear4(xd, c.point0, c.point1, 1), scale, c.t[1]);
      const __m256d norm = _mm256_sqrt_pd(_mm256_add_pd(
          _mm256_add_pd(_mm256_mul_pd(nx, nx), _mm256_mul_pd(ny, ny)),
          _mm256_mul_pd(nz, nz)));
      predicted = _mm256_cvtpd_ps(_mm256_mul_pd(_mm256_mul_pd(norm, nhz), q));
    }
  }
  if constexpr (kOcclusion && kPlanar) {
    predicted = _mm256_cvtpd_ps(_mm256_mul_pd(_mm256_mul_pd(nz, nhz), q));
  }
  const __m256d in_front = _mm256_and_pd(_mm256_cmp_pd(nz, zero, _CMP_GT_OQ),
                                         _mm256_cmp_pd(nhz, zero, _CMP_GT_OQ));
  const __m256d in_view = _mm256_and_pd(
      _mm256_and_pd(_mm256_cmp_pd(x1, zero, _CMP_GE_OQ),
                    _mm256_cmp_pd(y1, zero, _CMP_GE_OQ)),
      _mm256_and_pd(_mm256_cmp_pd(x1, _mm256_set1_pd(c.x_max), _CMP_LE_OQ),
                    _mm256_cmp_pd(y1, _mm256_set1_pd(c.y_max), _CMP_LE_OQ)));
  code = _mm256_blendv_pd(_mm256_set1_pd(3.0), zero, in_view);
  code = _mm256_blendv_pd(_mm256_set1_pd(2.0), code, in_front);
  code = _mm256_blendv_pd(_mm256_set1_pd(1.0), code, has_depth);
}

// Pass A for the 8 pixels at x, AVX2.
template <Geometry kGeometry, bool kOcclusion>
__attribute__((PANCONVERT_AVX2)) inline Block8 ProjectAvx2(
    const float* __restrict depth, int x, const RowCoefficients& c) {
  const __m256d lane = _mm256_set_pd(3.0, 2.0, 1.0, 0.0);
  const __m256d xa = _mm256_add_pd(_mm256_set1_pd(x), lane);
  const __m256d xb = _mm256_add_pd(_mm256_set1_pd(x + 4), lane);
  __m256d x1a, y1a, code_a, x1b, y1b, code_b;
  __m128 pred_a = _mm_setzero_ps(), pred_b = _mm_setzero_ps();
  Project4<kGeometry, kOcclusion>(depth + x, xa, c, x1a, y1a, pred_a, code_a);
  Project4<kGeometry, kOcclusion>(
      depth + x + 4, xb, c, x1b, y1b, pred_b, code_b);
  Block8 r;
  r.code = _mm256_set_m128i(_mm256_cvttpd_epi32(code_b),
                            _mm256_cvttpd_epi32(code_a));
  if constexpr (kOcclusion) {
    // Non-candidates may hold NaN or huge positions: clamp before the cast.
    const __m256d zero = _mm256_setzero_pd();
    const __m256d cand_a = _mm256_cmp_pd(code_a, zero, _CMP_EQ_OQ);
    const __m256d cand_b = _mm256_cmp_pd(code_b, zero, _CMP_EQ_OQ);
    r.xi = _mm256_set_m128i(_mm256_cvttpd_epi32(_mm256_and_pd(cand_b, x1b)),
                            _mm256_cvttpd_epi32(_mm256_and_pd(cand_a, x1a)));
    r.yi = _mm256_set_m128i(_mm256_cvttpd_epi32(_mm256_and_pd(cand_b, y1b)),
                            _mm256_cvttpd_epi32(_mm256_and_pd(cand_a, y1a)));
    r.predicted = _mm256_set_m128(pred_b, pred_a);
  }
  const __m256d row = _mm256_set1_pd(c.y);
  r.u = _mm256_set_m128(_mm256_cvtpd_ps(_mm256_sub_pd(x1b, xb)),
                        _mm256_cvtpd_ps(_mm256_sub_pd(x1a, xa)));
  r.v = _mm256_set_m128(_mm256_cvtpd_ps(_mm256_sub_pd(y1b, row)),
                        _mm256_cvtpd_ps(_mm256_sub_pd(y1a, row)));
  return r;
}

// Pass A for the 8 pixels at x, AVX-512 (one body: see RowScalar).
template <Geometry kGeometry, bool kOcclusion>
__attribute__((PANCONVERT_AVX512)) inline Block8 ProjectAvx512(
    const float* __restrict depth, int x, const RowCoefficients& c) {
  constexpr bool kPlanar = kGeometry != Geometry::kDistance;
  const __m512d zero = _mm512_setzero_pd();
  const __m512d inf = _mm512_set1_pd(std::numeric_limits<double>::infinity());
  const __m512d xd = _mm512_add_pd(
      _mm512_set1_pd(x), _mm512_set_pd(7.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.0, 0.0));
  const __m512d d = _mm512_cvtps_pd(_mm256_loadu_ps(depth + x));
  __mmask8 has_depth = _mm512_cmp_pd_mask(d, zero, _CMP_GT_OQ) &
                       _mm512_cmp_pd_mask(d, inf, _CMP_LT_OQ);
  __m512d nz, nhz, q, x1, y1;
  Block8 r;
  if constexpr (kGeometry == Geometry::kPinholePlanar) {
    const __m512d nhx =
        AffineUnitScale8(d, Linear8(xd, c.pixel0, c.pixel1, 0), c.b[0]);
    const __m512d nhy =
        AffineUnitScale8(d, Linear8(xd, c.pixel0, c.pixel1, 1), c.b[1]);
    nhz = AffineUnitScale8(d, Linear8(xd, c.pixel0, c.pixel1, 2), c.b[2]);
    nz = nhz;
    q = _mm512_div_pd(_mm512_set1_pd(1.0), nhz);
    x1 = _mm512_mul_pd(nhx, q);
    y1 = _mm512_mul_pd(nhy, q);
  } else {
    const __m512d rz = Linear8(xd, c.ray0, c.ray1, 2);
    __m512d scale = rz;
    if constexpr (!kPlanar) {
      const __m512d rx = Linear8(xd, c.ray0, c.ray1, 0);
      const __m512d ry = Linear8(xd, c.ray0, c.ray1, 1);
      scale = _mm512_sqrt_pd(_mm512_add_pd(
          _mm512_add_pd(_mm512_mul_pd(rx, rx), _mm512_mul_pd(ry, ry)),
          _mm512_mul_pd(rz, rz)));
    }
    has_depth &= _mm512_cmp_pd_mask(scale, zero, _CMP_GT_OQ);
    nz = Affine8(d, Linear8(xd, c.point0, c.point1, 2), scale, c.t[2]);
    const __m512d nhx =
        Affine8(d, Linear8(xd, c.pixel0, c.pixel1, 0), scale, c.b[0]);
    const __m512d nhy =
        Affine8(d, Linear8(xd, c.pixel0, c.pixel1, 1), scale, c.b[1]);
    nhz = Affine8(d, Linear8(xd, c.pixel0, c.pixel1, 2), scale, c.b[2]);
    q = _mm512_div_pd(_mm512_set1_pd(1.0), _mm512_mul_pd(nhz, scale));
    x1 = _mm512_mul_pd(_mm512_mul_pd(nhx, scale), q);
    y1 = _mm512_mul_pd(_mm512_mul_pd(nhy, scale), q);
    if constexpr (kOcclusion && !kPlanar) {
      const __m512d nx =
          Affine8(d, Linear8(xd, c.point0, c.point1, 0), scale, c.t[0]);
      const __m512d ny =
          Affine8(d, Linear8(xd, c.point0, c.point1, 1), scale, c.t[1]);
      const __m512d norm = _mm512_sqrt_pd(_mm512_add_pd(
          _mm512_add_pd(_mm512_mul_pd(nx, nx), _mm512_mul_pd(ny, ny)),
          _mm512_mul_pd(nz, nz)));
      r.predicted = _mm512_cvtpd_ps(_mm512_mul_pd(_mm512_mul_pd(norm, nhz), q));
    }
  }
  if constexpr (kOcclusion && kPlanar) {
    r.predicted = _mm512_cvtpd_ps(_mm512_mul_pd(_mm512_mul_pd(nz, nhz), q));
  }
  const __mmask8 in_front = _mm512_cmp_pd_mask(nz, zero, _CMP_GT_OQ) &
                            _mm512_cmp_pd_mask(nhz, zero, _CMP_GT_OQ);
  const __mmask8 in_view =
      _mm512_cmp_pd_mask(x1, zero, _CMP_GE_OQ) &
      _mm512_cmp_pd_mask(y1, zero, _CMP_GE_OQ) &
      _mm512_cmp_pd_mask(x1, _mm512_set1_pd(c.x_max), _CMP_LE_OQ) &
      _mm512_cmp_pd_mask(y1, _mm512_set1_pd(c.y_max), _CMP_LE_OQ);
  const __m256i zero_i = _mm256_setzero_si256();
  r.code = _mm256_mask_mov_epi32(_mm256_set1_epi32(3), in_view, zero_i);
  r.code = _mm256_mask_mov_epi32(_mm256_set1_epi32(2), in_front, r.code);
  r.code = _mm256_mask_mov_epi32(_mm256_set1_epi32(1), has_depth, r.code);
  if constexpr (kOcclusion) {
    // Non-candidates may hold NaN or huge positions: clamp before the cast.
    const __mmask8 candidate = has_depth & in_front & in_view;
    r.xi = _mm512_cvttpd_epi32(_mm512_maskz_mov_pd(candidate, x1));
    r.yi = _mm512_cvttpd_epi32(_mm512_maskz_mov_pd(candidate, y1));
  }
  r.u = _mm512_cvtpd_ps(_mm512_sub_pd(x1, xd));
  r.v = _mm512_cvtpd_ps(_mm512_sub_pd(y1, _mm512_set1_pd(c.y)));
  return r;
}

// Stores pass A's results of the 8 pixels at j of the chunk: the neighbour
// indices of RowScalar, as pair loads. Each pixel's neighbour pair in a row
// is one 8-byte load at i00 + dx - 1: (v00, v01) when dx = 1, (left, v00) at
// the last column, where v01 must repeat v00 (pass B selects). The loads
// stay inside the map since width1 >= 2.
__attribute__((PANCONVERT_AVX2)) inline void StorePassA(
    const Block8& block, int j, const RowCoefficients& c, ChunkScratch& s) {
  const __m256i one = _mm256_set1_epi32(1);
  const __m256i dx =
      _mm256_and_si256(_mm256_cmpgt_epi32(_mm256_set1_epi32(c.width1),
                                          _mm256_add_epi32(block.xi, one)),
                       one);
  const __m256i step = _mm256_set1_epi32(c.depth1_step);
  const __m256i dy =
      _mm256_and_si256(_mm256_cmpgt_epi32(_mm256_set1_epi32(c.height1),
                                          _mm256_add_epi32(block.yi, one)),
                       step);
  const __m256i top = _mm256_add_epi32(
      _mm256_add_epi32(_mm256_mullo_epi32(block.yi, step), block.xi),
      _mm256_sub_epi32(dx, one));
  _mm256_store_si256(reinterpret_cast<__m256i*>(s.top + j), top);
  _mm256_store_si256(reinterpret_cast<__m256i*>(s.bottom + j),
                     _mm256_add_epi32(top, dy));
  _mm256_store_si256(reinterpret_cast<__m256i*>(s.right + j), dx);
  _mm256_store_si256(reinterpret_cast<__m256i*>(s.code + j), block.code);
  _mm256_store_ps(s.predicted + j, block.predicted);
  _mm256_store_ps(s.u + j, block.u);
  _mm256_store_ps(s.v + j, block.v);
}

// Two neighbouring floats of the target map at each of p0 and p1.
__attribute__((PANCONVERT_AVX2)) inline __m128 LoadPairs(const float* p0,
                                                         const float* p1) {
  const __m128 low =
      _mm_castsi128_ps(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p0)));
  return _mm_loadh_pi(low, reinterpret_cast<const __m64*>(p1));
}

// The neighbour values of the 8 pixels whose pair-load indices are at
// index[0..7]: (v0, v1) = (left, right) values of the pair.
__attribute__((PANCONVERT_AVX2)) inline void LoadNeighbours(
    const float* m, const int32_t* index, __m256& v0, __m256& v1) {
  // Pairs of pixels (0, 1), (2, 3) in the low lane, (4, 5), (6, 7) high.
  const __m256 p01 = _mm256_set_m128(LoadPairs(m + index[4], m + index[5]),
                                     LoadPairs(m + index[0], m + index[1]));
  const __m256 p23 = _mm256_set_m128(LoadPairs(m + index[6], m + index[7]),
                                     LoadPairs(m + index[2], m + index[3]));
  v0 = _mm256_shuffle_ps(p01, p23, _MM_SHUFFLE(2, 0, 2, 0));
  v1 = _mm256_shuffle_ps(p01, p23, _MM_SHUFFLE(3, 1, 3, 1));
}

// |v - z| where v is a usable target depth (finite, > 0), +inf elsewhere.
__attribute__((PANCONVERT_AVX2)) inline __m256 GapAvx2(__m256 v, __m256 z) {
  const __m256 zero = _mm256_setzero_ps();
  const __m256 inf = _mm256_set1_ps(std::numeric_limits<float>::infinity());
  const __m256 abs_mask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
  const __m256 d = _mm256_and_ps(_mm256_sub_ps(v, z), abs_mask);
  const __m256 usable = _mm256_and_ps(_mm256_cmp_ps(v, zero, _CMP_GT_OQ),
                                      _mm256_cmp_ps(v, inf, _CMP_LT_OQ));
  return _mm256_blendv_ps(inf, d, usable);
}
__attribute__((PANCONVERT_AVX512)) inline __m256 GapAvx512(__m256 v, __m256 z) {
  const __m256 inf = _mm256_set1_ps(std::numeric_limits<float>::infinity());
  const __mmask8 usable =
      _mm256_cmp_ps_mask(v, _mm256_setzero_ps(), _CMP_GT_OQ) &
      _mm256_cmp_ps_mask(v, inf, _CMP_LT_OQ);
  const __m256 d = _mm256_and_ps(
      _mm256_sub_ps(v, z), _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff)));
  return _mm256_mask_blend_ps(usable, inf, d);
}

// Pass B's occlusion test of the 8 pixels at j: their final codes.
__attribute__((PANCONVERT_AVX2)) inline __m256i OcclusionAvx2(
    const ChunkScratch& s, int j, const RowCoefficients& c) {
  __m256 t0, v01, b0, v11;
  LoadNeighbours(c.depth1, s.top + j, t0, v01);
  LoadNeighbours(c.depth1, s.bottom + j, b0, v11);
  const __m256i zero_i = _mm256_setzero_si256();
  const __m256 last_column = _mm256_castsi256_ps(_mm256_cmpeq_epi32(
      _mm256_load_si256(reinterpret_cast<const __m256i*>(s.right + j)),
      zero_i));
  const __m256 v00 = _mm256_blendv_ps(t0, v01, last_column);
  const __m256 v10 = _mm256_blendv_ps(b0, v11, last_column);
  const __m256 z = _mm256_load_ps(s.predicted + j);
  const __m256 g00 = GapAvx2(v00, z), g01 = GapAvx2(v01, z),
               g10 = GapAvx2(v10, z), g11 = GapAvx2(v11, z);
  const __m256 a = _mm256_cmp_ps(g01, g00, _CMP_LT_OQ);
  const __m256 ga = _mm256_blendv_ps(g00, g01, a);
  const __m256 va = _mm256_blendv_ps(v00, v01, a);
  const __m256 b = _mm256_cmp_ps(g11, g10, _CMP_LT_OQ);
  const __m256 gb = _mm256_blendv_ps(g10, g11, b);
  const __m256 vb = _mm256_blendv_ps(v10, v11, b);
  const __m256 closer = _mm256_cmp_ps(gb, ga, _CMP_LT_OQ);
  const __m256 best_gap = _mm256_blendv_ps(ga, gb, closer);
  const __m256 best = _mm256_blendv_ps(va, vb, closer);
  const __m256 visible = _mm256_and_ps(
      _mm256_cmp_ps(best_gap,
                    _mm256_set1_ps(std::numeric_limits<float>::infinity()),
                    _CMP_LT_OQ),
      _mm256_cmp_ps(best_gap,
                    _mm256_mul_ps(_mm256_set1_ps(c.threshold), best),
                    _CMP_LE_OQ));
  const __m256i code =
      _mm256_load_si256(reinterpret_cast<const __m256i*>(s.code + j));
  const __m256i hidden = _mm256_andnot_si256(_mm256_castps_si256(visible),
                                             _mm256_cmpeq_epi32(code, zero_i));
  return _mm256_blendv_epi8(code, _mm256_set1_epi32(4), hidden);
}

__attribute__((PANCONVERT_AVX512)) inline __m256i OcclusionAvx512(
    const ChunkScratch& s, int j, const RowCoefficients& c) {
  __m256 t0, v01, b0, v11;
  LoadNeighbours(c.depth1, s.top + j, t0, v01);
  LoadNeighbours(c.depth1, s.bottom + j, b0, v11);
  const __m256i right =
      _mm256_load_si256(reinterpret_cast<const __m256i*>(s.right + j));
  const __mmask8 has_right = _mm256_test_epi32_mask(right, right);
  const __m256 v00 = _mm256_mask_blend_ps(has_right, v01, t0);
  const __m256 v10 = _mm256_mask_blend_ps(has_right, v11, b0);
  const __m256 z = _mm256_load_ps(s.predicted + j);
  const __m256 g00 = GapAvx512(v00, z), g01 = GapAvx512(v01, z),
               g10 = GapAvx512(v10, z), g11 = GapAvx512(v11, z);
  const __mmask8 a = _mm256_cmp_ps_mask(g01, g00, _CMP_LT_OQ);
  const __m256 ga = _mm256_mask_blend_ps(a, g00, g01);
  const __m256 va = _mm256_mask_blend_ps(a, v00, v01);
  const __mmask8 b = _mm256_cmp_ps_mask(g11, g10, _CMP_LT_OQ);
  const __m256 gb = _mm256_mask_blend_ps(b, g10, g11);
  const __m256 vb = _mm256_mask_blend_ps(b, v10, v11);
  const __mmask8 closer = _mm256_cmp_ps_mask(gb, ga, _CMP_LT_OQ);
  const __m256 best_gap = _mm256_mask_blend_ps(closer, ga, gb);
  const __m256 best = _mm256_mask_blend_ps(closer, va, vb);
  const __mmask8 visible =
      _mm256_cmp_ps_mask(best_gap,
                         _mm256_set1_ps(std::numeric_limits<float>::infinity()),
                         _CMP_LT_OQ) &
      _mm256_cmp_ps_mask(best_gap,
                         _mm256_mul_ps(_mm256_set1_ps(c.threshold), best),
                         _CMP_LE_OQ);
  const __m256i code =
      _mm256_load_si256(reinterpret_cast<const __m256i*>(s.code + j));
  const __mmask8 candidate =
      _mm256_cmpeq_epi32_mask(code, _mm256_setzero_si256());
  return _mm256_mask_mov_epi32(
      code, candidate & ~visible, _mm256_set1_epi32(4));
}

// The outputs of the 8 pixels at x from their final codes and flow.
__attribute__((PANCONVERT_AVX2)) inline void StoreOutputs(
    __m256i code,
    __m256 u_all,
    __m256 v_all,
    int x,
    float* __restrict flow,
    uint8_t* __restrict valid,
    uint8_t* __restrict status) {
  const __m256 ok =
      _mm256_castsi256_ps(_mm256_cmpeq_epi32(code, _mm256_setzero_si256()));
  const __m256 u = _mm256_and_ps(ok, u_all);
  const __m256 v = _mm256_and_ps(ok, v_all);
  // (u0 v0 u1 v1 | u4 v4 u5 v5) and (u2 v2 u3 v3 | u6 v6 u7 v7).
  const __m256 low = _mm256_unpacklo_ps(u, v);
  const __m256 high = _mm256_unpackhi_ps(u, v);
  _mm256_storeu_ps(flow + 2 * x, _mm256_permute2f128_ps(low, high, 0x20));
  _mm256_storeu_ps(flow + 2 * x + 8, _mm256_permute2f128_ps(low, high, 0x31));
  const __m128i code16 = _mm_packus_epi32(_mm256_castsi256_si128(code),
                                          _mm256_extracti128_si256(code, 1));
  const __m128i code8 = _mm_packus_epi16(code16, _mm_setzero_si128());
  _mm_storel_epi64(reinterpret_cast<__m128i*>(status + x), code8);
  _mm_storel_epi64(reinterpret_cast<__m128i*>(valid + x),
                   _mm_cmpeq_epi8(code8, _mm_setzero_si128()));
}

// Pass B prefetches the target-map line of the pixel this many ahead (one
// line per 8 pixels and row usually covers them all); measured 5-10 % faster.
constexpr int kPrefetchAhead = 32;

__attribute__((PANCONVERT_AVX2)) inline void Prefetch(const float* p) {
  _mm_prefetch(reinterpret_cast<const char*>(p), _MM_HINT_T0);
}

// The vector row kernel: pixels [0, returned value) of the row, a multiple
// of 8 (RowScalar does the rest); Project and Occlusion are the AVX2 or
// AVX-512 versions.
#define PANCONVERT_ROW_BODY(Project, Occlusion)                              \
  const int end = width - width % 8;                                         \
  if constexpr (!kOcclusion) {                                               \
    for (int x = 0; x < end; x += 8) {                                       \
      const Block8 block = Project<kGeometry, false>(depth, x, c);           \
      StoreOutputs(block.code, block.u, block.v, x, flow, valid, status);    \
    }                                                                        \
    return end;                                                              \
  }                                                                          \
  ChunkScratch scratch;                                                      \
  for (int x0 = 0; x0 < end; x0 += kChunk) {                                 \
    const int n = std::min(kChunk, end - x0);                                \
    for (int j = 0; j < n; j += 8) {                                         \
      StorePassA(Project<kGeometry, true>(depth, x0 + j, c), j, c, scratch); \
    }                                                                        \
    for (int j = 0; j < n; j += 8) {                                         \
      if (j + kPrefetchAhead < n) {                                          \
        Prefetch(c.depth1 + scratch.top[j + kPrefetchAhead]);                \
        Prefetch(c.depth1 + scratch.bottom[j + kPrefetchAhead]);             \
      }                                                                      \
      StoreOutputs(Occlusion(scratch, j, c),                                 \
                   _mm256_load_ps(scratch.u + j),                            \
                   _mm256_load_ps(scratch.v + j),                            \
                   x0 + j,                                                   \
                   flow,                                                     \
                   valid,                                                    \
                   status);                                                  \
    }                                                                        \
  }                                                                          \
  return end;

template <Geometry kGeometry, bool kOcclusion>
__attribute__((target("avx2"))) int RowAvx2(const float* __restrict depth,
                                            int width,
                                            const RowCoefficients& c,
                                            float* __restrict flow,
                                            uint8_t* __restrict valid,
                                            uint8_t* __restrict status) {
  PANCONVERT_ROW_BODY(ProjectAvx2, OcclusionAvx2)
}

template <Geometry kGeometry, bool kOcclusion>
__attribute__((target("avx512f,avx512vl,avx512dq,avx512bw"))) int RowAvx512(
    const float* __restrict depth,
    int width,
    const RowCoefficients& c,
    float* __restrict flow,
    uint8_t* __restrict valid,
    uint8_t* __restrict status) {
  PANCONVERT_ROW_BODY(ProjectAvx512, OcclusionAvx512)
}
#undef PANCONVERT_ROW_BODY
#undef PANCONVERT_AVX2
#undef PANCONVERT_AVX512
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif
#endif

// One row of DepthPoseToFlow with the kernel of `level`: the vector kernel
// does the row's 8-pixel blocks, the scalar one the rest.
template <Geometry kGeometry, bool kOcclusion>
void Row(const float* depth,
         int width,
         const RowCoefficients& c,
         int level,
         float* flow,
         uint8_t* valid,
         uint8_t* status) {
  int begin = 0;
#ifdef PANCONVERT_HAVE_AVX2_KERNELS
  // width1 >= 2: the pair loads of the vector kernels need a left neighbour.
  if (kOcclusion && c.width1 < 2) level = 0;
  if (level == 2) {
    begin =
        RowAvx512<kGeometry, kOcclusion>(depth, width, c, flow, valid, status);
  } else if (level == 1) {
    begin =
        RowAvx2<kGeometry, kOcclusion>(depth, width, c, flow, valid, status);
  }
#else
  (void)level;
#endif
  // kPinholePlanar gives the same bytes as kPlanar (see Geometry).
  RowScalar<kGeometry != Geometry::kDistance, kOcclusion>(
      depth, begin, width, c, flow, valid, status);
}

}  // namespace

RowKernel SelectRowKernel(Geometry geometry, bool occlusion_test) {
  switch (geometry) {
    case Geometry::kPinholePlanar:
      return occlusion_test ? Row<Geometry::kPinholePlanar, true>
                            : Row<Geometry::kPinholePlanar, false>;
    case Geometry::kPlanar:
      return occlusion_test ? Row<Geometry::kPlanar, true>
                            : Row<Geometry::kPlanar, false>;
    case Geometry::kDistance:
      return occlusion_test ? Row<Geometry::kDistance, true>
                            : Row<Geometry::kDistance, false>;
  }
  return nullptr;
}

}  // namespace depth_flow_rows

namespace internal {

int WidestDepthFlowKernelLevel() {
#ifdef PANCONVERT_HAVE_AVX2_KERNELS
  static const int level =
      __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
              __builtin_cpu_supports("avx512dq") &&
              __builtin_cpu_supports("avx512bw")
          ? kAvx512DepthFlowKernel
      : __builtin_cpu_supports("avx2") ? kAvx2DepthFlowKernel
                                       : kScalarDepthFlowKernel;
  return level;
#else
  return kScalarDepthFlowKernel;
#endif
}

}  // namespace internal

}  // namespace panconvert
