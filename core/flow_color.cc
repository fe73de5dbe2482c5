#include "core/flow_color.h"

#include "core/check.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>

namespace panconvert {
namespace {

using Wheel = std::array<cv::Vec3b, kFlowColorWheelSize>;

// The Middlebury wheel: six ramps, each starting at a primary or secondary
// colour and moving one channel linearly (255 * i / n, truncated).
Wheel BuildWheel() {
  constexpr int kRedYellow = 15;
  constexpr int kYellowGreen = 6;
  constexpr int kGreenCyan = 4;
  constexpr int kCyanBlue = 11;
  constexpr int kBlueMagenta = 13;
  constexpr int kMagentaRed = 6;
  static_assert(kRedYellow + kYellowGreen + kGreenCyan + kCyanBlue +
                    kBlueMagenta + kMagentaRed ==
                kFlowColorWheelSize);
  Wheel wheel;
  int index = 0;
  const auto ramp = [](int i, int n) {
    return static_cast<uint8_t>(255 * i / n);
  };
  const auto down = [](int i, int n) {
    return static_cast<uint8_t>(255 - 255 * i / n);
  };
  for (int i = 0; i < kRedYellow; ++i) {
    wheel[index++] = {255, ramp(i, kRedYellow), 0};
  }
  for (int i = 0; i < kYellowGreen; ++i) {
    wheel[index++] = {down(i, kYellowGreen), 255, 0};
  }
  for (int i = 0; i < kGreenCyan; ++i) {
    wheel[index++] = {0, 255, ramp(i, kGreenCyan)};
  }
  for (int i = 0; i < kCyanBlue; ++i) {
    wheel[index++] = {0, down(i, kCyanBlue), 255};
  }
  for (int i = 0; i < kBlueMagenta; ++i) {
    wheel[index++] = {ramp(i, kBlueMagenta), 0, 255};
  }
  for (int i = 0; i < kMagentaRed; ++i) {
    wheel[index++] = {255, 0, down(i, kMagentaRed)};
  }
  return wheel;
}

const Wheel& GetWheel() {
  static const Wheel wheel = BuildWheel();
  return wheel;
}

// BGR colour of a finite flow vector already divided by the radius. Computed
// on the 0..255 scale (the reference divides by 255 and multiplies back; the
// values are the same up to that rounding).
cv::Vec3b ColorOfNormalizedFlow(double fu, double fv) {
  const Wheel& wheel = GetWheel();
  // Signed zeros would put +u on either side of the wheel's seam.
  fu += 0.0;
  fv += 0.0;
  const double radius = std::hypot(fu, fv);
  const double hue = std::atan2(-fv, -fu) / std::numbers::pi;  // [-1, 1]
  const double position = (hue + 1.0) / 2.0 * (kFlowColorWheelSize - 1);
  const int k0 =
      std::clamp(static_cast<int>(position), 0, kFlowColorWheelSize - 1);
  const int k1 = (k0 + 1) % kFlowColorWheelSize;
  const double f = position - k0;
  cv::Vec3b bgr;
  for (int channel = 0; channel < 3; ++channel) {  // r, g, b
    const double wheel_value =
        (1.0 - f) * wheel[k0][channel] + f * wheel[k1][channel];
    const double value = radius <= 1.0 ? 255.0 - radius * (255.0 - wheel_value)
                                       : 0.75 * wheel_value;
    bgr[2 - channel] = static_cast<uint8_t>(std::clamp(value, 0.0, 255.0));
  }
  return bgr;
}

}  // namespace

cv::Vec3b FlowColorWheel(int index) {
  PANCONVERT_CHECK_MSG(index >= 0 && index < kFlowColorWheelSize,
                       "FlowColorWheel: index must be in [0, "
                           << kFlowColorWheelSize - 1 << "], got " << index);
  return GetWheel()[index];
}

cv::Mat FlowToColor(const cv::Mat& flow,
                    const cv::Mat& valid,
                    double max_radius) {
  PANCONVERT_CHECK_MSG(!flow.empty(), "FlowToColor: flow is empty");
  PANCONVERT_CHECK_MSG(flow.type() == CV_32FC2 && flow.dims == 2,
                       "FlowToColor: flow must be a CV_32FC2 matrix, got "
                           << cv::typeToString(flow.type()));
  PANCONVERT_CHECK_MSG(
      valid.empty() || (valid.type() == CV_8UC1 && valid.size() == flow.size()),
      "FlowToColor: valid must be empty or CV_8UC1 of the flow's size "
          << flow.cols << "x" << flow.rows << ", got "
          << cv::typeToString(valid.type()) << " " << valid.cols << "x"
          << valid.rows);
  PANCONVERT_CHECK_MSG(
      std::isfinite(max_radius),
      "FlowToColor: max_radius must be finite, got " << max_radius);

  const auto is_shown = [&](int y, int x) {
    const cv::Vec2f f = flow.at<cv::Vec2f>(y, x);
    return (valid.empty() || valid.at<uint8_t>(y, x) != 0) &&
           std::isfinite(f[0]) && std::isfinite(f[1]);
  };
  double radius = max_radius;
  if (radius <= 0.0) {
    radius = 0.0;
    for (int y = 0; y < flow.rows; ++y) {
      for (int x = 0; x < flow.cols; ++x) {
        if (!is_shown(y, x)) continue;
        const cv::Vec2f f = flow.at<cv::Vec2f>(y, x);
        radius = std::max(radius, std::hypot(double{f[0]}, double{f[1]}));
      }
    }
    if (radius == 0.0) radius = 1.0;
  }

  cv::Mat color(flow.rows, flow.cols, CV_8UC3);
  for (int y = 0; y < flow.rows; ++y) {
    cv::Vec3b* color_row = color.ptr<cv::Vec3b>(y);
    for (int x = 0; x < flow.cols; ++x) {
      if (!is_shown(y, x)) {
        color_row[x] = cv::Vec3b(0, 0, 0);
        continue;
      }
      const cv::Vec2f f = flow.at<cv::Vec2f>(y, x);
      color_row[x] = ColorOfNormalizedFlow(f[0] / radius, f[1] / radius);
    }
  }
  return color;
}

cv::Mat FlowColorLegend(int size) {
  PANCONVERT_CHECK_MSG(
      size >= 2 && size <= 16384,
      "FlowColorLegend: size must be in [2, 16384], got " << size);
  const double centre = (size - 1) / 2.0;
  cv::Mat flow(size, size, CV_32FC2);
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      flow.at<cv::Vec2f>(y, x) = cv::Vec2f(static_cast<float>(x - centre),
                                           static_cast<float>(y - centre));
    }
  }
  return FlowToColor(flow, cv::Mat(), centre);
}

}  // namespace panconvert
