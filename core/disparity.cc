#include "core/disparity.h"

#include "core/check.h"
#include "core/disparity_levels.h"
#include "core/float_image.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>

#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace panconvert {
namespace {

// One row: flow (sign * d, 0) and mask 255 where d is valid, else (0, 0) and
// 0. NaN fails every comparison, so it lands in the invalid branch; d >=
// lowest is d > 0 (or d >= 0 with zero_is_valid) without a branch.
constexpr float kInfinity = std::numeric_limits<float>::infinity();

struct DisparityRowParams {
  float sign;
  float lowest;
  float max_disparity;
};

// Each row function returns how many finite disparities it invalidated for
// being >= max_disparity alone (max_disparity > lowest, so they pass the
// lower test).
int DisparityRowPortable(const float* src,
                         float* flow,
                         uint8_t* valid,
                         int n,
                         const DisparityRowParams& p) {
  int beyond = 0;
  for (int x = 0; x < n; ++x) {
    const float value = src[x];
    const bool ok = value >= p.lowest && value < p.max_disparity;
    beyond += static_cast<int>(value >= p.max_disparity) &
              static_cast<int>(value < kInfinity);
    flow[2 * x] = ok ? p.sign * value : 0.0f;
    flow[2 * x + 1] = 0.0f;
    valid[x] = ok ? kValid : kInvalid;
  }
  return beyond;
}

#if defined(__x86_64__) && !defined(PANCONVERT_NO_SIMD_KERNELS)
#define PANCONVERT_HAVE_SIMD_DISPARITY 1

// The kernel reads 4 bytes and writes 9 per pixel; GCC does not vectorise the
// interleaved (u, 0) store together with the byte mask (measured 0.55 ms per
// 1024x768 map, against 0.13 ms here, which is memcpy speed). Same compares
// and the same multiply as the portable row, so the bits are identical.
__attribute__((target("avx2"))) int DisparityRowAvx2(
    const float* src,
    float* flow,
    uint8_t* valid,
    int n,
    const DisparityRowParams& p) {
  const __m256 lowest = _mm256_set1_ps(p.lowest);
  const __m256 highest = _mm256_set1_ps(p.max_disparity);
  const __m256 sign = _mm256_set1_ps(p.sign);
  const __m256 zero = _mm256_setzero_ps();
  const __m256 infinity = _mm256_set1_ps(kInfinity);
  int beyond = 0;
  int x = 0;
  for (; x + 8 <= n; x += 8) {
    const __m256 d = _mm256_loadu_ps(src + x);
    const __m256 ok = _mm256_and_ps(_mm256_cmp_ps(d, lowest, _CMP_GE_OQ),
                                    _mm256_cmp_ps(d, highest, _CMP_LT_OQ));
    beyond += __builtin_popcount(static_cast<unsigned>(_mm256_movemask_ps(
        _mm256_and_ps(_mm256_cmp_ps(d, highest, _CMP_GE_OQ),
                      _mm256_cmp_ps(d, infinity, _CMP_LT_OQ)))));
    const __m256 u = _mm256_and_ps(ok, _mm256_mul_ps(d, sign));
    const __m256 low = _mm256_unpacklo_ps(u, zero);   // u0 0 u1 0 | u4 0 u5 0
    const __m256 high = _mm256_unpackhi_ps(u, zero);  // u2 0 u3 0 | u6 0 u7 0
    _mm256_storeu_ps(flow + 2 * x, _mm256_permute2f128_ps(low, high, 0x20));
    _mm256_storeu_ps(flow + 2 * x + 8, _mm256_permute2f128_ps(low, high, 0x31));
    // All-ones lanes saturate to 0xff (kValid) through both packs.
    const __m256i lanes = _mm256_castps_si256(ok);
    const __m128i words = _mm_packs_epi32(_mm256_castsi256_si128(lanes),
                                          _mm256_extracti128_si256(lanes, 1));
    _mm_storel_epi64(reinterpret_cast<__m128i*>(valid + x),
                     _mm_packs_epi16(words, words));
  }
  return beyond +
         DisparityRowPortable(src + x, flow + 2 * x, valid + x, n - x, p);
}
#endif

using DisparityRowFn =
    int (*)(const float*, float*, uint8_t*, int, const DisparityRowParams&);

// The widest row function this CPU runs up to `max_level`.
DisparityRowFn RowForLevel(int max_level) {
#ifdef PANCONVERT_HAVE_SIMD_DISPARITY
  if (max_level >= internal::kAvx2DisparityKernel &&
      internal::WidestDisparityKernelLevel() >=
          internal::kAvx2DisparityKernel) {
    return DisparityRowAvx2;
  }
#else
  (void)max_level;
#endif
  return DisparityRowPortable;
}

}  // namespace

FlowField DisparityToFlow(const cv::Mat& disparity,
                          StereoReference reference,
                          const DisparityToFlowOptions& options) {
  return internal::DisparityToFlowAtKernelLevel(
      internal::WidestDisparityKernelLevel(), disparity, reference, options);
}

namespace internal {

int WidestDisparityKernelLevel() {
#ifdef PANCONVERT_HAVE_SIMD_DISPARITY
  static const int level = __builtin_cpu_supports("avx2")
                               ? kAvx2DisparityKernel
                               : kPortableDisparityKernel;
  return level;
#else
  return kPortableDisparityKernel;
#endif
}

FlowField DisparityToFlowAtKernelLevel(int max_level,
                                       const cv::Mat& disparity,
                                       StereoReference reference,
                                       const DisparityToFlowOptions& options) {
  const cv::Mat d = SingleChannelAsFloat32(disparity, "disparity");
  const float sign = reference == StereoReference::kLeft ? -1.0f : 1.0f;
  FlowField out{cv::Mat(d.size(), CV_32FC2), cv::Mat(d.size(), CV_8UC1)};
  const DisparityRowParams params{
      sign,
      options.zero_is_valid ? 0.0f : std::nextafter(0.0f, 1.0f),
      options.max_disparity > 0.0 ? static_cast<float>(options.max_disparity)
                                  : FlowValidityBound(d.cols, d.rows)};
  const DisparityRowFn row = RowForLevel(max_level);
  std::atomic<uint64_t> beyond{0};
  // Rows in parallel (memory-bound).
  tbb::parallel_for(tbb::blocked_range<int>(0, d.rows, 16),
                    [&](const tbb::blocked_range<int>& rows) {
                      uint64_t count = 0;
                      for (int y = rows.begin(); y < rows.end(); ++y) {
                        count +=
                            static_cast<uint64_t>(row(d.ptr<float>(y),
                                                      out.flow.ptr<float>(y),
                                                      out.valid.ptr<uint8_t>(y),
                                                      d.cols,
                                                      params));
                      }
                      beyond += count;
                    });
  out.bound_invalidated = beyond.load();
  return out;
}

}  // namespace internal

cv::Mat FlowToDisparity(const cv::Mat& flow, StereoReference reference) {
  PANCONVERT_CHECK_MSG(!flow.empty() && flow.type() == CV_32FC2,
                       "flow must be a non-empty CV_32FC2 matrix");
  const float sign = reference == StereoReference::kLeft ? -1.0f : 1.0f;
  cv::Mat disparity(flow.size(), CV_32FC1);
  for (int y = 0; y < flow.rows; ++y) {
    const cv::Vec2f* src = flow.ptr<cv::Vec2f>(y);
    float* dst = disparity.ptr<float>(y);
    for (int x = 0; x < flow.cols; ++x) dst[x] = sign * src[x][0];
  }
  return disparity;
}

}  // namespace panconvert
