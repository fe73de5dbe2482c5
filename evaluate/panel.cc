#include "evaluate/panel.h"

#include "core/flow_color.h"
#include "core/metrics.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

namespace panconvert {
namespace {

constexpr int kCaptionHeight = 26;
constexpr int kGap = 4;
const cv::Scalar kBackground(40, 40, 40);
const cv::Scalar kText(235, 235, 235);
// Census distance shown at the top of the error colour bar.
constexpr double kMaxShownError = 0.5;
constexpr int kLegendHeight = 190;

cv::Mat ToBgr(const cv::Mat& image) {
  cv::Mat out;
  if (image.type() == CV_8UC3) return image;
  if (image.type() == CV_8UC1) {
    cv::cvtColor(image, out, cv::COLOR_GRAY2BGR);
    return out;
  }
  if (image.type() == CV_8UC4) {
    cv::cvtColor(image, out, cv::COLOR_BGRA2BGR);
    return out;
  }
  if (image.type() == CV_32FC1) {
    cv::Mat gray;
    image.convertTo(gray, CV_8UC1);
    cv::cvtColor(gray, out, cv::COLOR_GRAY2BGR);
    return out;
  }
  throw std::invalid_argument("MakeSamplePanel: unsupported image type");
}

void PutText(cv::Mat& canvas,
             const std::string& text,
             cv::Point origin,
             double scale = 0.5,
             const cv::Scalar& colour = kText) {
  cv::putText(canvas,
              text,
              origin,
              cv::FONT_HERSHEY_SIMPLEX,
              scale,
              colour,
              1,
              cv::LINE_AA);
}

// A captioned tile: the image scaled to `size` (nearest neighbour when
// enlarging, so pixels stay visible; area when shrinking).
cv::Mat Tile(const cv::Mat& image,
             const cv::Size& size,
             const std::string& caption) {
  cv::Mat tile(size.height + kCaptionHeight, size.width, CV_8UC3, kBackground);
  cv::Mat scaled;
  const bool shrink = size.width < image.cols;
  cv::resize(ToBgr(image),
             scaled,
             size,
             0,
             0,
             shrink ? cv::INTER_AREA : cv::INTER_NEAREST);
  scaled.copyTo(tile(cv::Rect(0, kCaptionHeight, size.width, size.height)));
  PutText(tile, caption, cv::Point(6, 18));
  return tile;
}

std::string Fixed(const char* format, double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), format, value);
  return buffer;
}

}  // namespace

cv::Mat ErrorToColor(const cv::Mat& error, double max_error) {
  if (error.type() != CV_32FC1) {
    throw std::invalid_argument("ErrorToColor: error must be CV_32FC1");
  }
  if (!(max_error > 0.0)) {
    throw std::invalid_argument("ErrorToColor: max_error must be > 0");
  }
  cv::Mat scaled(error.size(), CV_8UC1);
  for (int y = 0; y < error.rows; ++y) {
    const float* e = error.ptr<float>(y);
    uint8_t* s = scaled.ptr<uint8_t>(y);
    for (int x = 0; x < error.cols; ++x) {
      const double t = std::isfinite(e[x]) ? e[x] / max_error : 0.0;
      s[x] = static_cast<uint8_t>(std::lround(255.0 * std::clamp(t, 0.0, 1.0)));
    }
  }
  cv::Mat colour;
  cv::applyColorMap(scaled, colour, cv::COLORMAP_INFERNO);
  for (int y = 0; y < error.rows; ++y) {
    const float* e = error.ptr<float>(y);
    cv::Vec3b* c = colour.ptr<cv::Vec3b>(y);
    for (int x = 0; x < error.cols; ++x)
      if (!std::isfinite(e[x])) c[x] = cv::Vec3b(128, 128, 128);
  }
  return colour;
}

namespace {

// "img1 (target)", with its size when it differs from img0's. Built by
// appending: GCC 12 reports a false -Wrestrict on a chain of operator+.
std::string Image1Caption(const cv::Size& size0, const cv::Size& size1) {
  std::string caption = "img1 (target)";
  if (size1 != size0) {
    caption.append(" ");
    caption.append(std::to_string(size1.width));
    caption.append("x");
    caption.append(std::to_string(size1.height));
    caption.append(", scaled");
  }
  return caption;
}

// 1, 2 or 5 x 10^k, the smallest >= value, at least 1 (px).
double NiceScale(double value) {
  if (!(value > 1.0)) return 1.0;
  double step = std::pow(10.0, std::floor(std::log10(value)));
  for (const double m : {1.0, 2.0, 5.0, 10.0})
    if (m * step >= value) return m * step;
  return 10.0 * step;
}

double MaxValidFlow(const FlowField& flow) {
  double max_flow = 0.0;
  for (int y = 0; y < flow.flow.rows; ++y)
    for (int x = 0; x < flow.flow.cols; ++x)
      if (flow.valid.at<uint8_t>(y, x) != 0) {
        const cv::Vec2f f = flow.flow.at<cv::Vec2f>(y, x);
        max_flow = std::max(max_flow, std::hypot(double{f[0]}, double{f[1]}));
      }
  return max_flow;
}

// White where the census test ran, gray where valid but out of view.
cv::Mat TestedMask(const FlowField& flow, const ConventionCheck& check) {
  cv::Mat mask(flow.valid.size(), CV_8UC3, cv::Scalar(0, 0, 0));
  for (int y = 0; y < mask.rows; ++y)
    for (int x = 0; x < mask.cols; ++x) {
      if (flow.valid.at<uint8_t>(y, x) == 0) continue;
      mask.at<cv::Vec3b>(y, x) = std::isfinite(check.error_map.at<float>(y, x))
                                     ? cv::Vec3b(255, 255, 255)
                                     : cv::Vec3b(110, 110, 110);
    }
  return mask;
}

// A horizontal colour bar of ErrorToColor from 0 to max_error at (x, y).
void DrawErrorBar(cv::Mat& canvas, int x, int y, int width, double max_error) {
  cv::Mat ramp(1, width, CV_32FC1);
  for (int i = 0; i < width; ++i)
    ramp.at<float>(0, i) = static_cast<float>(max_error * i / (width - 1));
  cv::Mat bar;
  cv::resize(ErrorToColor(ramp, max_error),
             bar,
             cv::Size(width, 18),
             0,
             0,
             cv::INTER_NEAREST);
  bar.copyTo(canvas(cv::Rect(x, y, width, 18)));
}

// Beside the end-point error tile: its colour bar in px and the mean.
void DrawEndPointErrorLegend(cv::Mat& canvas,
                             const EndPointError& epe,
                             cv::Point origin) {
  const int bar_w = 240;
  PutText(canvas,
          "end-point error |predicted - GT| (px)",
          cv::Point(origin.x, origin.y + 18),
          0.5);
  DrawErrorBar(canvas, origin.x, origin.y + 28, bar_w, epe.scale_px);
  PutText(canvas, "0 px", cv::Point(origin.x, origin.y + 64), 0.45);
  PutText(canvas,
          Fixed(">= %g px", epe.scale_px),
          cv::Point(origin.x + bar_w - 70, origin.y + 64),
          0.45);
  const double density = epe.gt_pixels > 0
                             ? 100.0 * static_cast<double>(epe.pixels) /
                                   static_cast<double>(epe.gt_pixels)
                             : 0.0;
  PutText(canvas,
          "mean EPE " + Fixed("%.3f px", epe.mean) + " over " +
              std::to_string(epe.pixels) + " pixels (" +
              Fixed("%.1f", density) + " % of GT-valid)",
          cv::Point(origin.x, origin.y + 92),
          0.5);
}

// The legend strip at `top`: colour wheel, census error bar, verdict and
// ratios.
void DrawLegend(cv::Mat& canvas,
                const ConventionCheck& check,
                const std::string& title,
                double max_flow,
                bool predicted,
                int top) {
  const int width = canvas.cols;
  const int wheel = 110;
  FlowColorLegend(wheel).copyTo(canvas(cv::Rect(kGap, top + 4, wheel, wheel)));
  PutText(canvas, "flow: full colour", cv::Point(kGap, top + wheel + 20), 0.4);
  PutText(canvas,
          "= " + Fixed("%.1f px", max_flow),
          cv::Point(kGap, top + wheel + 36),
          0.4);
  const int bar_x = kGap + wheel + 16;
  const int bar_w = 180;
  PutText(canvas, "census error", cv::Point(bar_x, top + 18), 0.45);
  DrawErrorBar(canvas, bar_x, top + 26, bar_w, kMaxShownError);
  PutText(canvas, "0", cv::Point(bar_x, top + 60), 0.4);
  PutText(canvas,
          Fixed(">= %.1f", kMaxShownError),
          cv::Point(bar_x + bar_w - 50, top + 60),
          0.4);

  const int text_x = bar_x + bar_w + 24;
  PutText(canvas, title, cv::Point(text_x, top + 20), 0.55);
  const cv::Scalar verdict_colour =
      check.verdict == Verdict::kPass   ? cv::Scalar(90, 220, 90)
      : check.verdict == Verdict::kFail ? cv::Scalar(80, 80, 255)
                                        : cv::Scalar(60, 190, 230);
  PutText(canvas,
          std::string(VerdictName(check.verdict)) + ": " + check.reason,
          cv::Point(text_x, top + 42),
          0.5,
          verdict_colour);
  PutText(canvas,
          std::string(predicted ? "prediction" : "GT") + " error " +
              Fixed("%.3f", check.gt_error) + ", median |flow| " +
              Fixed("%.2f px", check.median_flow_px) +
              (predicted ? ", ratios alt/prediction:" : ", ratios alt/GT:"),
          cv::Point(text_x, top + 62),
          0.45);
  int line = 0;
  for (const AlternativeResult& r : check.alternatives) {
    const int column = line / 6;
    const int x = text_x + column * 400;
    const int y = top + 82 + 17 * (line % 6);
    std::string text = std::string(AlternativeName(r.alternative)) + ": ";
    text += r.tested ? Fixed("%.2f", r.ratio) + " " +
                           std::string(VerdictName(r.verdict))
                     : std::string("untested");
    const cv::Scalar colour =
        !r.tested                     ? cv::Scalar(150, 150, 150)
        : r.verdict == Verdict::kFail ? cv::Scalar(80, 80, 255)
        : r.verdict == Verdict::kPass ? kText
                                      : cv::Scalar(60, 190, 230);
    if (x < width - 40) PutText(canvas, text, cv::Point(x, y), 0.4, colour);
    ++line;
  }
}

}  // namespace

EndPointError ComputeEndPointError(const FlowField& flow,
                                   const FlowField& ground_truth) {
  if (flow.flow.size() != ground_truth.flow.size() ||
      flow.valid.size() != flow.flow.size() ||
      ground_truth.valid.size() != ground_truth.flow.size()) {
    throw std::invalid_argument(
        "ComputeEndPointError: flow and ground truth differ in size");
  }
  EndPointError result;
  result.map = cv::Mat(flow.flow.size(),
                       CV_32FC1,
                       cv::Scalar(std::numeric_limits<float>::quiet_NaN()));
  cv::Mat compared;
  cv::bitwise_and(flow.valid, ground_truth.valid, compared);
  std::vector<float> errors;
  for (int y = 0; y < compared.rows; ++y) {
    const cv::Vec2f* f = flow.flow.ptr<cv::Vec2f>(y);
    const cv::Vec2f* g = ground_truth.flow.ptr<cv::Vec2f>(y);
    const uint8_t* c = compared.ptr<uint8_t>(y);
    float* e = result.map.ptr<float>(y);
    for (int x = 0; x < compared.cols; ++x) {
      if (c[x] == 0) continue;
      e[x] = static_cast<float>(
          std::hypot(double{f[x][0]} - g[x][0], double{f[x][1]} - g[x][1]));
      errors.push_back(e[x]);
    }
  }
  // The mean as `infer` takes it (core/metrics.h), so the two agree.
  FlowMetricsAccumulator metrics;
  metrics.Add(flow.flow, ground_truth.flow, compared);
  result.pixels = metrics.count();
  result.mean = metrics.Result().epe;
  result.gt_pixels = cv::countNonZero(ground_truth.valid);
  if (!errors.empty()) {
    const size_t k = (errors.size() * 95) / 100;
    std::nth_element(errors.begin(),
                     errors.begin() + static_cast<std::ptrdiff_t>(k),
                     errors.end());
    result.scale_px = NiceScale(errors[std::min(k, errors.size() - 1)]);
  }
  return result;
}

std::vector<std::string> SamplePanelTiles(const PanelOptions& options) {
  const bool predicted = options.predicted_flow;
  std::vector<std::string> tiles = {
      "img0 (reference)",
      "img1 (target)",
      predicted ? "predicted flow (colour wheel, undefined black)"
                : "GT flow (colour wheel, invalid black)",
      predicted ? "img1 warped into img0 with the prediction (gray)"
                : "img1 warped into img0 with GT (gray)",
      "census error (gray = not tested)",
      predicted ? "defined: white tested, gray out of view"
                : "valid: white tested, gray out of view",
  };
  if (options.ground_truth)
    tiles.emplace_back("end-point error vs GT (gray = not compared)");
  return tiles;
}

cv::Mat MakeSamplePanel(const cv::Mat& image0,
                        const cv::Mat& image1,
                        const FlowField& flow,
                        const ConventionCheck& check,
                        const std::string& title,
                        const PanelOptions& options) {
  if (image0.empty() || image1.empty() || flow.flow.size() != image0.size() ||
      check.error_map.size() != image0.size() ||
      check.warped_gray.size() != image0.size()) {
    throw std::invalid_argument(
        "MakeSamplePanel: images, flow and check maps must match img0");
  }
  if (options.tile_width < 64) {
    throw std::invalid_argument("MakeSamplePanel: tile_width must be >= 64");
  }
  if (options.ground_truth &&
      options.ground_truth->flow.size() != image0.size()) {
    throw std::invalid_argument(
        "MakeSamplePanel: the ground truth must match img0");
  }
  const int tw = options.tile_width;
  const int th =
      std::max(1,
               static_cast<int>(std::lround(static_cast<double>(tw) *
                                            image0.rows / image0.cols)));
  const cv::Size size(tw, th);
  const double max_flow = MaxValidFlow(flow);
  const std::vector<std::string> captions = SamplePanelTiles(options);
  const cv::Mat tiles[6] = {
      Tile(image0, size, captions[0]),
      Tile(image1, size, Image1Caption(image0.size(), image1.size())),
      Tile(FlowToColor(flow.flow, flow.valid, max_flow > 0 ? max_flow : 1.0),
           size,
           captions[2]),
      Tile(check.warped_gray, size, captions[3]),
      Tile(ErrorToColor(check.error_map, kMaxShownError), size, captions[4]),
      Tile(TestedMask(flow, check), size, captions[5]),
  };
  const int tile_h = th + kCaptionHeight;
  const int rows = options.ground_truth ? 3 : 2;
  const int width = 3 * tw + 4 * kGap;
  const int height = rows * tile_h + (rows + 1) * kGap + kLegendHeight;
  cv::Mat canvas(height, width, CV_8UC3, kBackground);
  for (int i = 0; i < 6; ++i) {
    const int col = i % 3, row = i / 3;
    tiles[i].copyTo(canvas(cv::Rect(
        kGap + col * (tw + kGap), kGap + row * (tile_h + kGap), tw, tile_h)));
  }
  if (options.ground_truth) {
    const EndPointError epe = ComputeEndPointError(flow, *options.ground_truth);
    const int top = kGap + 2 * (tile_h + kGap);
    Tile(ErrorToColor(epe.map, epe.scale_px), size, captions[6])
        .copyTo(canvas(cv::Rect(kGap, top, tw, tile_h)));
    DrawEndPointErrorLegend(
        canvas, epe, cv::Point(2 * kGap + tw + 12, top + kCaptionHeight));
  }
  DrawLegend(canvas,
             check,
             title,
             max_flow,
             options.predicted_flow,
             rows * tile_h + (rows + 1) * kGap);
  return canvas;
}

}  // namespace panconvert
