#include "core/warp.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>

namespace panconvert {
namespace {

// I(x, y) = 2 x + 3 y + 1 (exact in float for small images).
cv::Mat LinearRamp(int width, int height, int type) {
  cv::Mat ramp(height, width, type);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const double value = 2.0 * x + 3.0 * y + 1.0;
      for (int c = 0; c < ramp.channels(); ++c) {
        const double channel_value = value + 10.0 * c;
        if (ramp.depth() == CV_8U) {
          ramp.ptr<uint8_t>(y)[x * ramp.channels() + c] =
              static_cast<uint8_t>(channel_value);
        } else {
          ramp.ptr<float>(y)[x * ramp.channels() + c] =
              static_cast<float>(channel_value);
        }
      }
    }
  }
  return ramp;
}

cv::Mat ConstantFlow(int width, int height, float u, float v) {
  return cv::Mat(height, width, CV_32FC2, cv::Scalar(u, v));
}

TEST(BackwardWarp, SubPixelShiftOfLinearRampIsExact) {
  for (const int type : {CV_8UC1, CV_8UC3, CV_32FC1, CV_32FC3}) {
    const cv::Mat image1 = LinearRamp(12, 9, type);
    const float u = 1.25f;
    const float v = 0.5f;
    const WarpResult warped = BackwardWarp(image1, ConstantFlow(8, 6, u, v));
    ASSERT_EQ(warped.image.type(), CV_MAKETYPE(CV_32F, image1.channels()));
    ASSERT_EQ(warped.image.size(), cv::Size(8, 6));
    for (int y = 0; y < 6; ++y) {
      for (int x = 0; x < 8; ++x) {
        ASSERT_EQ(warped.in_view.at<uint8_t>(y, x), 255);
        for (int c = 0; c < image1.channels(); ++c) {
          const double expected =
              2.0 * (x + u) + 3.0 * (y + v) + 1.0 + 10.0 * c;
          EXPECT_EQ(warped.image.ptr<float>(y)[x * image1.channels() + c],
                    static_cast<float>(expected))
              << "type " << type << " at " << x << "," << y << " c " << c;
        }
      }
    }
  }
}

TEST(BackwardWarp, LargeImageIsExactInEveryRowBlock) {
  // Large enough for tbb::parallel_for to split the rows.
  const int width = 320;
  const int height = 240;
  const cv::Mat image1 = LinearRamp(width, height, CV_32FC1);
  const WarpResult warped =
      BackwardWarp(image1, ConstantFlow(width, height, -0.625f, 0.75f));
  int mismatches = 0;
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const double tx = x - 0.625;
      const double ty = y + 0.75;
      const bool in_view = tx >= 0 && ty <= height - 1;
      const float expected =
          in_view ? static_cast<float>(2 * tx + 3 * ty + 1) : 0.0f;
      mismatches += warped.image.at<float>(y, x) != expected;
      mismatches += warped.in_view.at<uint8_t>(y, x) != (in_view ? 255 : 0);
    }
  }
  EXPECT_EQ(mismatches, 0);
}

TEST(BackwardWarp, NegativeAndPerPixelShiftsAreExact) {
  const cv::Mat image1 = LinearRamp(10, 10, CV_32FC1);
  cv::Mat flow(10, 10, CV_32FC2);
  for (int y = 0; y < 10; ++y) {
    for (int x = 0; x < 10; ++x) {
      flow.at<cv::Vec2f>(y, x) = cv::Vec2f(-0.375f * (x % 3), 0.125f * (y % 4));
    }
  }
  const WarpResult warped = BackwardWarp(image1, flow);
  for (int y = 0; y < 10; ++y) {
    for (int x = 0; x < 10; ++x) {
      const cv::Vec2f f = flow.at<cv::Vec2f>(y, x);
      const double tx = x + f[0];
      const double ty = y + f[1];
      const bool in_view = tx >= 0 && ty >= 0 && tx <= 9 && ty <= 9;
      ASSERT_EQ(warped.in_view.at<uint8_t>(y, x), in_view ? 255 : 0);
      const float expected =
          in_view ? static_cast<float>(2 * tx + 3 * ty + 1) : 0.f;
      EXPECT_EQ(warped.image.at<float>(y, x), expected);
    }
  }
}

TEST(BackwardWarp, BorderInViewRule) {
  // image1 is 5 x 4; flow (one row) targets chosen around the borders.
  const cv::Mat image1 = LinearRamp(5, 4, CV_32FC1);
  const float targets[][2] = {
      {4.0f, 3.0f},    // exactly the last column and row: in
      {0.0f, 0.0f},    // first pixel: in
      {4.3f, 1.0f},    // x = W - 0.7: out
      {-0.01f, 1.0f},  // x < 0: out
      {2.0f, 3.25f},   // y > H - 1: out
      {3.5f, 3.0f},    // between columns on the last row: in
  };
  const bool expected_in_view[] = {true, true, false, false, false, true};
  const int n = 6;
  cv::Mat flow(1, n, CV_32FC2);
  for (int i = 0; i < n; ++i) {
    // Pixel (i, 0) -> target: u = tx - i, v = ty.
    flow.at<cv::Vec2f>(0, i) = cv::Vec2f(targets[i][0] - i, targets[i][1]);
  }
  const WarpResult warped = BackwardWarp(image1, flow);
  for (int i = 0; i < n; ++i) {
    EXPECT_EQ(warped.in_view.at<uint8_t>(0, i), expected_in_view[i] ? 255 : 0)
        << "target " << i;
    if (expected_in_view[i]) {
      const double tx = i + static_cast<double>(flow.at<cv::Vec2f>(0, i)[0]);
      const double ty = flow.at<cv::Vec2f>(0, i)[1];
      EXPECT_NEAR(warped.image.at<float>(0, i), 2 * tx + 3 * ty + 1, 1e-5);
    } else {
      EXPECT_EQ(warped.image.at<float>(0, i), 0.0f);
    }
  }
  EXPECT_EQ(warped.image.at<float>(0, 0), 2.0f * 4 + 3.0f * 3 + 1);
}

TEST(BackwardWarp, LastColumnDoesNotReadPastTheRow) {
  // A one-column ROI of a larger matrix: reading past the last column would
  // pick up the NaN next to it.
  cv::Mat storage(3, 2, CV_32FC1, cv::Scalar(std::nanf("")));
  storage.col(0).setTo(7.0f);
  const cv::Mat image1 = storage.col(0);
  const WarpResult warped =
      BackwardWarp(image1, ConstantFlow(1, 3, 0.0f, 0.0f));
  for (int y = 0; y < 3; ++y) {
    EXPECT_EQ(warped.in_view.at<uint8_t>(y, 0), 255);
    EXPECT_EQ(warped.image.at<float>(y, 0), 7.0f);
  }
}

TEST(BackwardWarp, DifferentImageSizes) {
  // flow has img0's shape (3 x 2), image1 is 6 x 5.
  const cv::Mat image1 = LinearRamp(6, 5, CV_8UC1);
  const WarpResult warped =
      BackwardWarp(image1, ConstantFlow(3, 2, 3.0f, 3.0f));
  EXPECT_EQ(warped.image.size(), cv::Size(3, 2));
  EXPECT_EQ(warped.in_view.at<uint8_t>(1, 2), 255);  // target (5, 4): in
  EXPECT_EQ(warped.image.at<float>(1, 2), 2.0f * 5 + 3.0f * 4 + 1);
}

TEST(BackwardWarp, NonFiniteFlowIsOutOfView) {
  const cv::Mat image1 = LinearRamp(4, 4, CV_32FC1);
  cv::Mat flow = ConstantFlow(3, 1, 0.0f, 0.0f);
  flow.at<cv::Vec2f>(0, 0) = cv::Vec2f(std::nanf(""), 0.0f);
  flow.at<cv::Vec2f>(0, 1) =
      cv::Vec2f(0.0f, std::numeric_limits<float>::infinity());
  flow.at<cv::Vec2f>(0, 2) = cv::Vec2f(1e30f, -1e30f);
  const WarpResult warped = BackwardWarp(image1, flow);
  for (int x = 0; x < 3; ++x) {
    EXPECT_EQ(warped.in_view.at<uint8_t>(0, x), 0);
    EXPECT_EQ(warped.image.at<float>(0, x), 0.0f);
  }
}

TEST(BackwardWarp, RejectsBadArguments) {
  const cv::Mat image = LinearRamp(4, 4, CV_8UC1);
  const cv::Mat flow = ConstantFlow(4, 4, 0.f, 0.f);
  EXPECT_THROW(BackwardWarp(cv::Mat(), flow), std::invalid_argument);
  EXPECT_THROW(BackwardWarp(image, cv::Mat()), std::invalid_argument);
  EXPECT_THROW(BackwardWarp(image, cv::Mat(4, 4, CV_32FC1)),
               std::invalid_argument);
  EXPECT_THROW(BackwardWarp(image, cv::Mat(4, 4, CV_64FC2)),
               std::invalid_argument);
  EXPECT_THROW(BackwardWarp(cv::Mat(4, 4, CV_16UC1), flow),
               std::invalid_argument);
  EXPECT_THROW(BackwardWarp(cv::Mat(4, 4, CV_8UC2), flow),
               std::invalid_argument);
  EXPECT_THROW(BackwardWarp(cv::Mat(4, 4, CV_64FC1), flow),
               std::invalid_argument);
}

TEST(ForwardBackwardError, ConstantFlowAndItsNegationAreConsistent) {
  const cv::Mat fwd = ConstantFlow(8, 6, 1.5f, -0.75f);
  const cv::Mat bwd = ConstantFlow(8, 6, -1.5f, 0.75f);
  const ForwardBackwardResult fb = ForwardBackwardError(fwd, bwd);
  ASSERT_EQ(fb.error.type(), CV_32FC1);
  for (int y = 0; y < 6; ++y) {
    for (int x = 0; x < 8; ++x) {
      const bool in_view = x + 1.5 <= 7 && y - 0.75 >= 0;
      ASSERT_EQ(fb.in_view.at<uint8_t>(y, x), in_view ? 255 : 0)
          << x << "," << y;
      if (in_view) {
        EXPECT_EQ(fb.error.at<float>(y, x), 0.0f);
      } else {
        EXPECT_TRUE(std::isinf(fb.error.at<float>(y, x)));
      }
    }
  }
}

TEST(ForwardBackwardError, SamplesBackwardFlowBilinearly) {
  // Backward flow linear in x: B(x, y) = (0.5 x, -y); forward (0.5, 0) at
  // (0, 0) -> target (0.5, 0), B = (0.25, 0), error |(0.75, 0)| = 0.75.
  cv::Mat bwd(3, 4, CV_32FC2);
  for (int y = 0; y < 3; ++y) {
    for (int x = 0; x < 4; ++x) {
      bwd.at<cv::Vec2f>(y, x) = cv::Vec2f(0.5f * x, -1.0f * y);
    }
  }
  cv::Mat fwd = ConstantFlow(2, 2, 0.0f, 0.0f);
  fwd.at<cv::Vec2f>(0, 0) = cv::Vec2f(0.5f, 0.0f);
  fwd.at<cv::Vec2f>(1, 1) =
      cv::Vec2f(2.0f, 1.0f);  // target (3, 2): in, B = (1.5, -2)
  const ForwardBackwardResult fb = ForwardBackwardError(fwd, bwd);
  EXPECT_FLOAT_EQ(fb.error.at<float>(0, 0), 0.75f);
  EXPECT_FLOAT_EQ(fb.error.at<float>(1, 1), std::hypot(3.5f, -1.0f));
  EXPECT_FLOAT_EQ(fb.error.at<float>(0, 1), 0.5f);  // B(1, 0) = (0.5, 0)
  EXPECT_EQ(fb.in_view.at<uint8_t>(1, 1), 255);
}

TEST(ForwardBackwardError, RejectsBadArguments) {
  const cv::Mat flow = ConstantFlow(3, 3, 0.f, 0.f);
  EXPECT_THROW(ForwardBackwardError(flow, cv::Mat()), std::invalid_argument);
  EXPECT_THROW(ForwardBackwardError(cv::Mat(), flow), std::invalid_argument);
  EXPECT_THROW(ForwardBackwardError(flow, cv::Mat(3, 3, CV_32FC3)),
               std::invalid_argument);
}

TEST(ConsistencyConfidence, MatchesPanMatchFormula) {
  cv::Mat error(1, 5, CV_32FC1);
  error.at<float>(0, 0) = 0.0f;
  error.at<float>(0, 1) = 2.0f;
  error.at<float>(0, 2) = 10.0f;
  error.at<float>(0, 3) = std::numeric_limits<float>::infinity();
  error.at<float>(0, 4) = std::nanf("");
  const cv::Mat confidence = ConsistencyConfidence(error);
  EXPECT_EQ(confidence.at<float>(0, 0), 1.0f);
  EXPECT_FLOAT_EQ(confidence.at<float>(0, 1), 1.0f - std::tanh(0.2f));
  EXPECT_FLOAT_EQ(confidence.at<float>(0, 2), 1.0f - std::tanh(1.0f));
  EXPECT_EQ(confidence.at<float>(0, 3), 0.0f);
  EXPECT_EQ(confidence.at<float>(0, 4), 0.0f);
  EXPECT_FLOAT_EQ(ConsistencyConfidence(error, 0.5).at<float>(0, 1),
                  1.0f - std::tanh(1.0f));
  EXPECT_THROW(ConsistencyConfidence(error, 0.0), std::invalid_argument);
  EXPECT_THROW(ConsistencyConfidence(error, std::nan("")),
               std::invalid_argument);
  EXPECT_THROW(ConsistencyConfidence(cv::Mat(), 0.1), std::invalid_argument);
  EXPECT_THROW(ConsistencyConfidence(cv::Mat(2, 2, CV_64FC1), 0.1),
               std::invalid_argument);
}

}  // namespace
}  // namespace panconvert
