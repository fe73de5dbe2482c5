#include "core/flow_color.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <vector>

namespace panconvert {
namespace {

// The Middlebury wheel written out from its definition, independently of the
// library: (r, g, b) per entry.
std::vector<cv::Vec3i> ReferenceWheel() {
  std::vector<cv::Vec3i> wheel;
  for (int i = 0; i < 15; ++i) wheel.push_back({255, 255 * i / 15, 0});
  for (int i = 0; i < 6; ++i) wheel.push_back({255 - 255 * i / 6, 255, 0});
  for (int i = 0; i < 4; ++i) wheel.push_back({0, 255, 255 * i / 4});
  for (int i = 0; i < 11; ++i) wheel.push_back({0, 255 - 255 * i / 11, 255});
  for (int i = 0; i < 13; ++i) wheel.push_back({255 * i / 13, 0, 255});
  for (int i = 0; i < 6; ++i) wheel.push_back({255, 0, 255 - 255 * i / 6});
  return wheel;
}

// Expected BGR colour of wheel position `position` (0..54) at normalised
// magnitude `radius`, straight from the definition.
cv::Vec3b ExpectedColor(double position, double radius) {
  const std::vector<cv::Vec3i> wheel = ReferenceWheel();
  const int k0 = static_cast<int>(position);
  const int k1 = (k0 + 1) % 55;
  const double f = position - k0;
  cv::Vec3b bgr;
  for (int c = 0; c < 3; ++c) {
    const double w = (1 - f) * wheel[k0][c] + f * wheel[k1][c];
    const double value = radius <= 1 ? 255 - radius * (255 - w) : 0.75 * w;
    bgr[2 - c] = static_cast<uint8_t>(value);
  }
  return bgr;
}

cv::Vec3b ColorOf(float u, float v, double max_radius) {
  const cv::Mat flow(1, 1, CV_32FC2, cv::Scalar(u, v));
  return FlowToColor(flow, cv::Mat(), max_radius).at<cv::Vec3b>(0, 0);
}

TEST(FlowColorWheel, HasTheMiddleburyRamps) {
  const std::vector<cv::Vec3i> wheel = ReferenceWheel();
  ASSERT_EQ(static_cast<int>(wheel.size()), kFlowColorWheelSize);
  for (int i = 0; i < kFlowColorWheelSize; ++i) {
    const cv::Vec3b c = FlowColorWheel(i);
    EXPECT_EQ(cv::Vec3i(c[0], c[1], c[2]), wheel[i]) << "index " << i;
  }
  // Ramp starts: red, yellow, green, cyan, blue, magenta.
  EXPECT_EQ(FlowColorWheel(0), cv::Vec3b(255, 0, 0));
  EXPECT_EQ(FlowColorWheel(15), cv::Vec3b(255, 255, 0));
  EXPECT_EQ(FlowColorWheel(21), cv::Vec3b(0, 255, 0));
  EXPECT_EQ(FlowColorWheel(25), cv::Vec3b(0, 255, 255));
  EXPECT_EQ(FlowColorWheel(36), cv::Vec3b(0, 0, 255));
  EXPECT_EQ(FlowColorWheel(49), cv::Vec3b(255, 0, 255));
  EXPECT_THROW(FlowColorWheel(-1), std::invalid_argument);
  EXPECT_THROW(FlowColorWheel(55), std::invalid_argument);
}

TEST(FlowToColor, ZeroFlowIsWhite) {
  EXPECT_EQ(ColorOf(0.0f, 0.0f, 3.0), cv::Vec3b(255, 255, 255));
  EXPECT_EQ(ColorOf(-0.0f, -0.0f, 3.0), cv::Vec3b(255, 255, 255));
  // Auto radius with all-zero flow.
  const cv::Mat zero(3, 4, CV_32FC2, cv::Scalar(0, 0));
  const cv::Mat color = FlowToColor(zero);
  ASSERT_EQ(color.type(), CV_8UC3);
  EXPECT_EQ(cv::countNonZero(color.reshape(1) != 255), 0);
}

TEST(FlowToColor, AxisDirectionsHaveTheWheelColors) {
  // hue = atan2(-v, -u) / pi; position = (hue + 1) / 2 * 54.
  // +u: atan2(-0, -1) = -pi -> position 0 (red), also for v = -0.
  EXPECT_EQ(ColorOf(2.0f, 0.0f, 2.0), ExpectedColor(0.0, 1.0));
  EXPECT_EQ(ColorOf(2.0f, -0.0f, 2.0), ExpectedColor(0.0, 1.0));
  EXPECT_EQ(ColorOf(2.0f, 0.0f, 2.0), cv::Vec3b(0, 0, 255));  // BGR red
  // -u: atan2(0, 1) = 0 -> position 27 (cyan-blue ramp, i = 2).
  EXPECT_EQ(ColorOf(-2.0f, 0.0f, 2.0), ExpectedColor(27.0, 1.0));
  EXPECT_EQ(ColorOf(-2.0f, 0.0f, 2.0), cv::Vec3b(255, 255 - 255 * 2 / 11, 0));
  // +v: atan2(-1, 0) = -pi/2 -> position 13.5 (between red-yellow 13 and 14).
  EXPECT_EQ(ColorOf(0.0f, 2.0f, 2.0), ExpectedColor(13.5, 1.0));
  EXPECT_EQ(ColorOf(0.0f, 2.0f, 2.0), cv::Vec3b(0, (221 + 238) / 2, 255));
  // -v: atan2(1, 0) = pi/2 -> position 40.5 (blue-magenta 4 and 5).
  EXPECT_EQ(ColorOf(0.0f, -2.0f, 2.0), ExpectedColor(40.5, 1.0));
  // Half the radius: halfway to white.
  EXPECT_EQ(ColorOf(1.0f, 0.0f, 2.0), ExpectedColor(0.0, 0.5));
  EXPECT_EQ(ColorOf(1.0f, 0.0f, 2.0), cv::Vec3b(127, 127, 255));
  EXPECT_EQ(ColorOf(0.0f, 1.0f, 2.0), ExpectedColor(13.5, 0.5));
  // Beyond the radius: darkened by 0.75.
  EXPECT_EQ(ColorOf(4.0f, 0.0f, 2.0), cv::Vec3b(0, 0, 191));
  EXPECT_EQ(ColorOf(-5.0f, 0.0f, 2.0), ExpectedColor(27.0, 2.5));
}

TEST(FlowToColor, DiagonalInterpolatesBetweenEntries) {
  // (u, v) = (-1, -1): hue = atan2(1, 1) / pi = 0.25 -> position 33.75.
  EXPECT_EQ(ColorOf(-1.0f, -1.0f, 2.0),
            ExpectedColor(33.75, std::hypot(0.5, 0.5)));
  // (u, v) = (1, -1): hue = atan2(1, -1) / pi = 0.75 -> position 47.25.
  EXPECT_EQ(ColorOf(1.0f, -1.0f, 2.0),
            ExpectedColor(47.25, std::hypot(0.5, 0.5)));
}

TEST(FlowToColor, AutoRadiusUsesLargestValidMagnitude) {
  cv::Mat flow(1, 3, CV_32FC2, cv::Scalar(0, 0));
  flow.at<cv::Vec2f>(0, 0) = cv::Vec2f(1.0f, 0.0f);
  flow.at<cv::Vec2f>(0, 1) = cv::Vec2f(2.0f, 0.0f);
  flow.at<cv::Vec2f>(0, 2) = cv::Vec2f(100.0f, 0.0f);  // invalid, ignored
  cv::Mat valid(1, 3, CV_8UC1, cv::Scalar(255));
  valid.at<uint8_t>(0, 2) = 0;
  const cv::Mat color = FlowToColor(flow, valid, 0.0);
  EXPECT_EQ(color.at<cv::Vec3b>(0, 0), ExpectedColor(0.0, 0.5));
  EXPECT_EQ(color.at<cv::Vec3b>(0, 1), ExpectedColor(0.0, 1.0));
  EXPECT_EQ(color.at<cv::Vec3b>(0, 2), cv::Vec3b(0, 0, 0));
  EXPECT_EQ(FlowToColor(flow, valid, -1.0).at<cv::Vec3b>(0, 0),
            ExpectedColor(0.0, 0.5));
}

TEST(FlowToColor, InvalidAndNonFiniteAreBlack) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  cv::Mat flow(2, 2, CV_32FC2, cv::Scalar(1, 0));
  flow.at<cv::Vec2f>(0, 1) = cv::Vec2f(nan, 0.0f);
  flow.at<cv::Vec2f>(1, 0) = cv::Vec2f(0.0f, inf);
  cv::Mat valid(2, 2, CV_8UC1, cv::Scalar(255));
  valid.at<uint8_t>(1, 1) = 0;
  const cv::Mat color = FlowToColor(flow, valid);
  EXPECT_EQ(color.at<cv::Vec3b>(0, 0), cv::Vec3b(0, 0, 255));
  EXPECT_EQ(color.at<cv::Vec3b>(0, 1), cv::Vec3b(0, 0, 0));
  EXPECT_EQ(color.at<cv::Vec3b>(1, 0), cv::Vec3b(0, 0, 0));
  EXPECT_EQ(color.at<cv::Vec3b>(1, 1), cv::Vec3b(0, 0, 0));
  // All NaN: no crash, all black.
  const cv::Mat all_nan(3, 3, CV_32FC2, cv::Scalar(nan, nan));
  EXPECT_EQ(cv::countNonZero(FlowToColor(all_nan).reshape(1)), 0);
  // Huge finite values with a tiny radius do not crash.
  const cv::Mat huge(1, 1, CV_32FC2, cv::Scalar(3e38, -3e38));
  EXPECT_NO_THROW(FlowToColor(huge, cv::Mat(), 1e-300));
  EXPECT_NO_THROW(FlowToColor(huge));
}

TEST(FlowToColor, RejectsBadArguments) {
  const cv::Mat flow(2, 2, CV_32FC2, cv::Scalar(0, 0));
  EXPECT_THROW(FlowToColor(cv::Mat()), std::invalid_argument);
  EXPECT_THROW(FlowToColor(cv::Mat(2, 2, CV_32FC1)), std::invalid_argument);
  EXPECT_THROW(FlowToColor(cv::Mat(2, 2, CV_64FC2)), std::invalid_argument);
  EXPECT_THROW(FlowToColor(flow, cv::Mat(2, 3, CV_8UC1)),
               std::invalid_argument);
  EXPECT_THROW(FlowToColor(flow, cv::Mat(2, 2, CV_32FC1)),
               std::invalid_argument);
  EXPECT_THROW(FlowToColor(flow, cv::Mat(), std::nan("")),
               std::invalid_argument);
  EXPECT_THROW(
      FlowToColor(flow, cv::Mat(), std::numeric_limits<double>::infinity()),
      std::invalid_argument);
}

TEST(FlowColorLegend, ShowsTheWheel) {
  const cv::Mat legend = FlowColorLegend(101);
  ASSERT_EQ(legend.type(), CV_8UC3);
  ASSERT_EQ(legend.size(), cv::Size(101, 101));
  EXPECT_EQ(legend.at<cv::Vec3b>(50, 50), cv::Vec3b(255, 255, 255));   // centre
  EXPECT_EQ(legend.at<cv::Vec3b>(50, 100), ExpectedColor(0.0, 1.0));   // +u
  EXPECT_EQ(legend.at<cv::Vec3b>(50, 0), ExpectedColor(27.0, 1.0));    // -u
  EXPECT_EQ(legend.at<cv::Vec3b>(100, 50), ExpectedColor(13.5, 1.0));  // +v
  EXPECT_EQ(FlowColorLegend(2).size(), cv::Size(2, 2));
  EXPECT_THROW(FlowColorLegend(1), std::invalid_argument);
  EXPECT_THROW(FlowColorLegend(-5), std::invalid_argument);
}

}  // namespace
}  // namespace panconvert
