#include "core/disparity.h"

#include "core/disparity_levels.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iterator>
#include <limits>

namespace panconvert {
namespace {

// 1x5: the flow bound is 10 px (FlowValidityBound).
cv::Mat Disparity1x5() {
  cv::Mat d(1, 5, CV_32FC1);
  d.at<float>(0) = 2.5f;
  d.at<float>(1) = 0.0f;
  d.at<float>(2) = -3.0f;
  d.at<float>(3) = std::numeric_limits<float>::quiet_NaN();
  d.at<float>(4) = std::numeric_limits<float>::infinity();
  return d;
}

TEST(DisparityToFlow, LeftReference) {
  const FlowField f = DisparityToFlow(Disparity1x5(), StereoReference::kLeft);
  EXPECT_EQ(f.flow.at<cv::Vec2f>(0), cv::Vec2f(-2.5f, 0.0f));
  EXPECT_EQ(f.valid.at<uint8_t>(0), kValid);
  for (int x = 1; x < 5; ++x) {
    EXPECT_EQ(f.valid.at<uint8_t>(x), kInvalid) << "x = " << x;
    EXPECT_EQ(f.flow.at<cv::Vec2f>(x), cv::Vec2f(0.0f, 0.0f)) << "x = " << x;
  }
}

TEST(DisparityToFlow, RightReferenceAndZeroValid) {
  DisparityToFlowOptions options;
  options.zero_is_valid = true;
  const FlowField f =
      DisparityToFlow(Disparity1x5(), StereoReference::kRight, options);
  EXPECT_EQ(f.flow.at<cv::Vec2f>(0), cv::Vec2f(2.5f, 0.0f));
  EXPECT_EQ(f.valid.at<uint8_t>(1), kValid);
  EXPECT_EQ(f.valid.at<uint8_t>(2), kInvalid);
}

TEST(DisparityToFlow, RoundTripIsExact) {
  cv::Mat d(7, 201, CV_32FC1);  // bound 402 px
  cv::randu(d, 0.01, 400.0);
  for (StereoReference ref :
       {StereoReference::kLeft, StereoReference::kRight}) {
    const FlowField f = DisparityToFlow(d, ref);
    const cv::Mat back = FlowToDisparity(f.flow, ref);
    EXPECT_EQ(cv::norm(back, d, cv::NORM_INF), 0.0);
  }
}

TEST(DisparityToFlow, AcceptsFloat64AndRejectsBadInput) {
  cv::Mat d64(2, 2, CV_64FC1, cv::Scalar(3.25));
  EXPECT_EQ(
      DisparityToFlow(d64, StereoReference::kLeft).flow.at<cv::Vec2f>(1, 1),
      cv::Vec2f(-3.25f, 0.0f));
  EXPECT_THROW(DisparityToFlow(cv::Mat(), StereoReference::kLeft),
               std::invalid_argument);
  EXPECT_THROW(DisparityToFlow(cv::Mat(2, 2, CV_32FC2), StereoReference::kLeft),
               std::invalid_argument);
  EXPECT_THROW(DisparityToFlow(cv::Mat(2, 2, CV_16UC1), StereoReference::kLeft),
               std::invalid_argument);
  EXPECT_THROW(FlowToDisparity(cv::Mat(2, 2, CV_32FC1), StereoReference::kLeft),
               std::invalid_argument);
}

// The SIMD row must give the portable row's bits, including the row tails
// (widths that are not multiples of 8) and every special value.
TEST(DisparityToFlow, SimdRowsMatchThePortableRowBitForBit) {
  if (internal::WidestDisparityKernelLevel() < internal::kAvx2DisparityKernel) {
    GTEST_SKIP() << "level 1 (AVX2) not available on this processor or build";
  }
  const float specials[] = {0.0f,
                            -0.0f,
                            std::nextafter(0.0f, 1.0f),
                            -1.0f,
                            999.99994f,
                            1000.0f,
                            1e30f,
                            std::numeric_limits<float>::quiet_NaN(),
                            -std::numeric_limits<float>::quiet_NaN(),
                            std::numeric_limits<float>::infinity(),
                            -std::numeric_limits<float>::infinity(),
                            std::numeric_limits<float>::denorm_min()};
  // 7x53: row tails; 640x1000: rows at every alignment the SIMD loads and
  // stores meet (8000-byte flow rows).
  for (const cv::Size size : {cv::Size(53, 7), cv::Size(1000, 640)}) {
    cv::Mat d(size, CV_32FC1);
    cv::RNG rng(11);
    for (int i = 0; i < d.rows * d.cols; ++i) {
      d.at<float>(i) = rng.uniform(0, 4) == 0
                           ? specials[rng.uniform(0, std::size(specials))]
                           : rng.uniform(-50.0f, 1100.0f);
    }
    const auto same_bits = [](const cv::Mat& a, const cv::Mat& b) {
      return a.size() == b.size() && a.type() == b.type() &&
             std::equal(a.datastart, a.dataend, b.datastart);
    };
    for (const StereoReference reference :
         {StereoReference::kLeft, StereoReference::kRight}) {
      for (const bool zero_is_valid : {false, true}) {
        DisparityToFlowOptions options;
        options.zero_is_valid = zero_is_valid;
        const FlowField portable = internal::DisparityToFlowAtKernelLevel(
            internal::kPortableDisparityKernel, d, reference, options);
        const FlowField simd = internal::DisparityToFlowAtKernelLevel(
            internal::kAvx2DisparityKernel, d, reference, options);
        EXPECT_TRUE(same_bits(portable.flow, simd.flow));
        EXPECT_TRUE(same_bits(portable.valid, simd.valid));
        EXPECT_EQ(portable.bound_invalidated, simd.bound_invalidated);
      }
    }
  }
}

// The bound is 2 max(W, H) of the map: at 1920x1080 a close object's 1500
// px disparity stays valid (RAFT's 1000 px would drop it), one of 3840 px or
// more is invalid and counted, at every SIMD level; NaN, infinities and
// non-positive values are invalid but not the bound's.
TEST(DisparityToFlow, BoundIsTwiceTheLargerSideAndCountsWhatItDrops) {
  EXPECT_EQ(FlowValidityBound(1920, 1080), 3840.0f);
  EXPECT_EQ(FlowValidityBound(480, 640), 1280.0f);
  cv::Mat d(1080, 1920, CV_32FC1, cv::Scalar(20.0f));
  d.at<float>(0, 0) = 1500.0f;
  d.at<float>(5, 17) = std::nextafter(3840.0f, 0.0f);
  d.at<float>(7, 100) = 3840.0f;   // counted
  d.at<float>(9, 1919) = 5000.0f;  // counted
  d.at<float>(1079, 33) = 1e30f;   // counted
  d.at<float>(3, 3) = std::numeric_limits<float>::infinity();
  d.at<float>(3, 4) = std::numeric_limits<float>::quiet_NaN();
  d.at<float>(3, 5) = -2.0f;
  for (const int level : {0, 1}) {
    if (level > internal::WidestDisparityKernelLevel()) {
      std::printf("level %d not available on this processor or build\n", level);
      continue;
    }
    const FlowField f = internal::DisparityToFlowAtKernelLevel(
        level, d, StereoReference::kLeft);
    EXPECT_EQ(f.valid.at<uint8_t>(0, 0), kValid);
    EXPECT_EQ(f.flow.at<cv::Vec2f>(0, 0)[0], -1500.0f);
    EXPECT_EQ(f.valid.at<uint8_t>(5, 17), kValid);
    for (const cv::Point p : {cv::Point(100, 7),
                              cv::Point(1919, 9),
                              cv::Point(33, 1079),
                              cv::Point(3, 3),
                              cv::Point(4, 3),
                              cv::Point(5, 3)}) {
      EXPECT_EQ(f.valid.at<uint8_t>(p), kInvalid) << p;
    }
    EXPECT_EQ(f.bound_invalidated, 3u) << "level " << level;
    DisparityToFlowOptions capped;
    capped.max_disparity = 1000.0;  // a reader's own ceiling replaces it
    EXPECT_EQ(internal::DisparityToFlowAtKernelLevel(
                  level, d, StereoReference::kLeft, capped)
                  .bound_invalidated,
              5u);  // 1500 and 3840 - 1 ulp as well
  }
}

}  // namespace
}  // namespace panconvert
