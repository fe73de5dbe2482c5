#include "evaluate/matcher.h"

#include "core/check.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <utility>
#include <vector>

namespace panconvert {
namespace {

void CheckImagePair(const cv::Mat& img0, const cv::Mat& img1) {
  PANCONVERT_CHECK_MSG(!img0.empty() && !img1.empty(),
                       "matcher images must not be empty");
  PANCONVERT_CHECK_MSG(img0.type() == CV_8UC3 && img1.type() == CV_8UC3,
                       "matcher images must be CV_8UC3 (BGR), got "
                           << cv::typeToString(img0.type()) << " and "
                           << cv::typeToString(img1.type()));
  PANCONVERT_CHECK_MSG(img0.size() == img1.size(),
                       "matcher images differ in size: "
                           << img0.cols << "x" << img0.rows << " and "
                           << img1.cols << "x" << img1.rows);
}

// Valid where both components are finite; non-finite flow becomes (0, 0).
FlowField DenseFlowField(cv::Mat flow) {
  const cv::Size size = flow.size();
  FlowField result{std::move(flow), cv::Mat(size, CV_8UC1)};
  for (int y = 0; y < result.flow.rows; ++y) {
    cv::Vec2f* f = result.flow.ptr<cv::Vec2f>(y);
    uint8_t* v = result.valid.ptr<uint8_t>(y);
    for (int x = 0; x < result.flow.cols; ++x) {
      const bool ok = std::isfinite(f[x][0]) && std::isfinite(f[x][1]);
      if (!ok) f[x] = cv::Vec2f(0.0f, 0.0f);
      v[x] = ok ? kValid : kInvalid;
    }
  }
  return result;
}

// ---------------------------------------------------------------- DIS

class DisMatcher final : public Matcher {
 public:
  explicit DisMatcher(const DisMatcherOptions& options) : options_(options) {}

  std::string_view Name() const override { return "dis"; }

  FlowField Match(const cv::Mat& img0, const cv::Mat& img1) const override {
    CheckImagePair(img0, img1);
    cv::Mat gray0, gray1;
    cv::cvtColor(img0, gray0, cv::COLOR_BGR2GRAY);
    cv::cvtColor(img1, gray1, cv::COLOR_BGR2GRAY);
    // One instance per call: DISOpticalFlow keeps per-call state and is not
    // safe to share between threads.
    cv::Ptr<cv::DISOpticalFlow> dis =
        cv::DISOpticalFlow::create(options_.preset);
    cv::Mat flow;
    // calc(I0, I1, flow) gives I0(p) ~ I1(p + flow(p)): our convention.
    dis->calc(gray0, gray1, flow);
    PANCONVERT_CHECK_MSG(flow.type() == CV_32FC2 && flow.size() == img0.size(),
                         "DIS returned an unexpected flow matrix");
    return DenseFlowField(flow);
  }

 private:
  DisMatcherOptions options_;
};

// ---------------------------------------------------------------- SGBM

class SgbmMatcher final : public Matcher {
 public:
  explicit SgbmMatcher(const SgbmMatcherOptions& options) : options_(options) {}

  std::string_view Name() const override { return "sgbm"; }

  FlowField Match(const cv::Mat& img0, const cv::Mat& img1) const override {
    CheckImagePair(img0, img1);
    const bool mirrored = options_.reference == StereoSide::kRightReference;
    cv::Mat left = img0;
    cv::Mat right = img1;
    if (mirrored) {
      // Mirroring x' = W - 1 - x turns x_left = x_right + d into
      // x'_right = x'_left - d: the mirrored right view is a left view.
      cv::flip(img0, left, 1);
      cv::flip(img1, right, 1);
    }
    const int b = options_.block_size;
    cv::Ptr<cv::StereoSGBM> sgbm = cv::StereoSGBM::create(
        /*minDisparity=*/0,
        options_.num_disparities,
        b,
        /*P1=*/8 * 3 * b * b,
        /*P2=*/32 * 3 * b * b,
        /*disp12MaxDiff=*/1,
        /*preFilterCap=*/63,
        /*uniquenessRatio=*/10,
        /*speckleWindowSize=*/100,
        /*speckleRange=*/32,
        cv::StereoSGBM::MODE_SGBM_3WAY);
    cv::Mat disparity16;  // CV_16S, 16 * d; minDisparity - 1 = -1 -> -16
    sgbm->compute(left, right, disparity16);
    if (mirrored) cv::flip(disparity16, disparity16, 1);
    PANCONVERT_CHECK_MSG(
        disparity16.type() == CV_16SC1 && disparity16.size() == img0.size(),
        "SGBM returned an unexpected disparity matrix");

    const float sign = mirrored ? 1.0f : -1.0f;
    FlowField result{cv::Mat(img0.size(), CV_32FC2),
                     cv::Mat(img0.size(), CV_8UC1)};
    for (int y = 0; y < img0.rows; ++y) {
      const int16_t* d = disparity16.ptr<int16_t>(y);
      cv::Vec2f* f = result.flow.ptr<cv::Vec2f>(y);
      uint8_t* v = result.valid.ptr<uint8_t>(y);
      for (int x = 0; x < img0.cols; ++x) {
        const bool ok = d[x] >= 0;
        f[x] = ok ? cv::Vec2f(sign * static_cast<float>(d[x]) / 16.0f, 0.0f)
                  : cv::Vec2f(0.0f, 0.0f);
        v[x] = ok ? kValid : kInvalid;
      }
    }
    return result;
  }

 private:
  SgbmMatcherOptions options_;
};

// ---------------------------------------------------------------- ONNX

// Window starts along one side of length `length` (PanMatch tile.py): steps
// of tile - overlap from 0 while the window ends before the far edge, then
// one window flush with it. A side no longer than the tile is one window.
std::vector<std::pair<int, int>> TileWindows(int length,
                                             int tile,
                                             int overlap) {
  if (tile <= 0 || length <= tile) return {{0, length}};
  std::vector<std::pair<int, int>> windows;
  for (int start = 0; start + tile < length; start += tile - overlap) {
    windows.emplace_back(start, tile);
  }
  windows.emplace_back(length - tile, tile);
  return windows;
}

// Blends the flow of overlapping tiles, each weighted by a Gaussian around
// its centre: a streaming weighted mean in double with a per-pixel
// log-weight offset (so that narrow Gaussians never underflow to a zero
// weight sum). One tile (`tiled` false) gets weight 1.
class TileBlend {
 public:
  TileBlend(int width, int height, double sigma, bool tiled)
      : log_offset_(height,
                    width,
                    CV_64FC1,
                    cv::Scalar(-std::numeric_limits<double>::infinity())),
        weight_sum_(height, width, CV_64FC1, cv::Scalar(0.0)),
        flow_sum_(height, width, CV_64FC2, cv::Scalar(0.0, 0.0)),
        inv_two_sigma2_(1.0 / (2.0 * sigma * sigma)),
        tiled_(tiled) {}

  // Adds the network's (1, 2, h, w) output for `window`.
  void Add(const cv::Mat& out, const cv::Rect& window) {
    const int x0 = window.x, y0 = window.y;
    const int tw = window.width, th = window.height;
    const float* u = out.ptr<float>(0, 0);
    const float* v = out.ptr<float>(0, 1);
    for (int i = 0; i < th; ++i) {
      const double dy = (i + 0.5) / th - 0.5;
      double* offset = log_offset_.ptr<double>(y0 + i) + x0;
      double* wsum = weight_sum_.ptr<double>(y0 + i) + x0;
      cv::Vec2d* fsum = flow_sum_.ptr<cv::Vec2d>(y0 + i) + x0;
      for (int j = 0; j < tw; ++j) {
        const double dx = (j + 0.5) / tw - 0.5;
        const double log_w =
            tiled_ ? -(dx * dx + dy * dy) * inv_two_sigma2_ : 0.0;
        if (log_w > offset[j]) {
          const double scale = std::exp(offset[j] - log_w);
          wsum[j] *= scale;
          fsum[j] *= scale;
          offset[j] = log_w;
        }
        const double w = std::exp(log_w - offset[j]);
        const size_t k = static_cast<size_t>(i) * tw + j;
        wsum[j] += w;
        fsum[j][0] += w * static_cast<double>(u[k]);
        fsum[j][1] += w * static_cast<double>(v[k]);
      }
    }
  }

  // The blended flow of the `size` region whose top-left corner is at
  // (left, top).
  cv::Mat Mean(const cv::Size& size, int top, int left) const {
    cv::Mat flow(size, CV_32FC2);
    for (int y = 0; y < size.height; ++y) {
      const double* wsum = weight_sum_.ptr<double>(y + top) + left;
      const cv::Vec2d* fsum = flow_sum_.ptr<cv::Vec2d>(y + top) + left;
      cv::Vec2f* f = flow.ptr<cv::Vec2f>(y);
      for (int x = 0; x < size.width; ++x) {
        f[x] = cv::Vec2f(static_cast<float>(fsum[x][0] / wsum[x]),
                         static_cast<float>(fsum[x][1] / wsum[x]));
      }
    }
    return flow;
  }

 private:
  cv::Mat log_offset_;
  cv::Mat weight_sum_;
  cv::Mat flow_sum_;
  double inv_two_sigma2_;
  bool tiled_;
};

class OnnxMatcher final : public Matcher {
 public:
  OnnxMatcher(cv::dnn::Net net, const OnnxMatcherOptions& options)
      : net_(std::move(net)), options_(options) {
    if (options_.output_name.empty()) {
      const std::vector<std::string> outputs =
          net_.getUnconnectedOutLayersNames();
      PANCONVERT_CHECK_MSG(!outputs.empty(), "the ONNX model has no output");
      output_name_ = outputs.front();
    } else {
      output_name_ = options_.output_name;
    }
  }

  std::string_view Name() const override { return "onnx"; }
  MatcherTasks Tasks() const override { return options_.tasks; }

  FlowField Match(const cv::Mat& img0, const cv::Mat& img1) const override {
    CheckImagePair(img0, img1);
    if (options_.scale == 1.0) return MatchAtInputSize(img0, img1);
    const cv::Size size(
        std::max(1, static_cast<int>(std::lround(options_.scale * img0.cols))),
        std::max(1, static_cast<int>(std::lround(options_.scale * img0.rows))));
    const int interpolation =
        options_.scale < 1.0 ? cv::INTER_AREA : cv::INTER_LINEAR;
    cv::Mat small0, small1;
    cv::resize(img0, small0, size, 0.0, 0.0, interpolation);
    cv::resize(img1, small1, size, 0.0, 0.0, interpolation);
    const FlowField scaled = MatchAtInputSize(small0, small1);
    // cv::resize maps pixel centres affinely, x = (W / W') (x' + 0.5) - 0.5,
    // so displacements scale by W / W' (and H / H').
    cv::Mat flow;
    cv::resize(scaled.flow, flow, img0.size(), 0.0, 0.0, cv::INTER_LINEAR);
    // A pixel is valid when every low-resolution pixel its bilinear lookup
    // reads is valid (the resized 0/255 mask is then exactly 255).
    cv::Mat valid;
    cv::resize(scaled.valid, valid, img0.size(), 0.0, 0.0, cv::INTER_LINEAR);
    const double sx = static_cast<double>(img0.cols) / size.width;
    const double sy = static_cast<double>(img0.rows) / size.height;
    for (int y = 0; y < flow.rows; ++y) {
      cv::Vec2f* f = flow.ptr<cv::Vec2f>(y);
      uint8_t* v = valid.ptr<uint8_t>(y);
      for (int x = 0; x < flow.cols; ++x) {
        const bool ok = v[x] == kValid;
        f[x] = ok ? cv::Vec2f(static_cast<float>(sx * f[x][0]),
                              static_cast<float>(sy * f[x][1]))
                  : cv::Vec2f(0.0f, 0.0f);
        v[x] = ok ? kValid : kInvalid;
      }
    }
    return {flow, valid};
  }

 private:
  FlowField MatchAtInputSize(const cv::Mat& img0, const cv::Mat& img1) const {
    const int m = options_.size_multiple;
    const int pad_w = (m - img0.cols % m) % m;
    const int pad_h = (m - img0.rows % m) % m;
    const int left = pad_w / 2;
    const int top = pad_h / 2;
    cv::Mat padded0, padded1;
    cv::copyMakeBorder(img0,
                       padded0,
                       top,
                       pad_h - top,
                       left,
                       pad_w - left,
                       cv::BORDER_REPLICATE);
    cv::copyMakeBorder(img1,
                       padded1,
                       top,
                       pad_h - top,
                       left,
                       pad_w - left,
                       cv::BORDER_REPLICATE);

    const int width = padded0.cols;
    const int height = padded0.rows;
    const auto xs = TileWindows(width, options_.tile, options_.tile_overlap);
    const auto ys = TileWindows(height, options_.tile, options_.tile_overlap);
    TileBlend blend(
        width, height, options_.tile_sigma, xs.size() > 1 || ys.size() > 1);
    for (const auto& [y0, th] : ys) {
      for (const auto& [x0, tw] : xs) {
        const cv::Rect window(x0, y0, tw, th);
        blend.Add(Forward(padded0(window), padded1(window)), window);
      }
    }
    const cv::Mat flow = blend.Mean(img0.size(), top, left);
    return DenseFlowField(flow);
  }

  // Runs the network on one window; returns the (1, 2, h, w) CV_32F output.
  cv::Mat Forward(const cv::Mat& window0, const cv::Mat& window1) const {
    // float32 (1, 3, h, w), RGB, 0-255.
    const cv::Mat blob0 = cv::dnn::blobFromImage(
        window0, 1.0, cv::Size(), cv::Scalar(), /*swapRB=*/true, false, CV_32F);
    const cv::Mat blob1 = cv::dnn::blobFromImage(
        window1, 1.0, cv::Size(), cv::Scalar(), /*swapRB=*/true, false, CV_32F);
    cv::Mat out;
    {
      // cv::dnn::Net::forward mutates the network.
      std::lock_guard<std::mutex> lock(mutex_);
      try {
        net_.setInput(blob0, options_.input0_name);
        net_.setInput(blob1, options_.input1_name);
        out = net_.forward(output_name_).clone();
      } catch (const cv::Exception& e) {
        PANCONVERT_CHECK_MSG(false,
                             "OpenCV DNN failed on a "
                                 << window0.cols << "x" << window0.rows
                                 << " input: " << e.what());
      }
    }
    const bool shape_ok = out.type() == CV_32F && out.dims == 4 &&
                          out.size[0] == 1 && out.size[1] == 2 &&
                          out.size[2] == window0.rows &&
                          out.size[3] == window0.cols;
    if (!shape_ok) {
      std::string shape;
      for (int d = 0; d < out.dims; ++d) {
        shape += (d ? ", " : "") + std::to_string(out.size[d]);
      }
      PANCONVERT_CHECK_MSG(
          false,
          "output '" << output_name_ << "' is " << cv::typeToString(out.type())
                     << " (" << shape << "), expected CV_32F (1, 2, "
                     << window0.rows << ", " << window0.cols << ")");
    }
    return out;
  }

  mutable cv::dnn::Net net_;
  mutable std::mutex mutex_;
  OnnxMatcherOptions options_;
  std::string output_name_;
};

// The table of evaluate/matcher.h.
constexpr MatcherTaskRow kMatcherTasks[] = {
    {"dis", {true, true, true}, "dense 2-D flow between any two images"},
    {"sgbm",
     {false, true, false},
     "a disparity along the rows of a rectified pair (v = 0)"},
    {"onnx",
     {true, true, true},
     "the model contract's default; --model-tasks narrows it"},
};

}  // namespace

bool MatcherTasks::Estimates(std::string_view task) const {
  if (task == "stereo") return stereo;
  if (task == "posed") return posed;
  return flow;
}

std::string MatcherTasks::ToString() const {
  std::string text;
  const auto add = [&text](bool on, const char* name) {
    if (!on) return;
    if (!text.empty()) text += ", ";
    text += name;
  };
  add(flow, "flow");
  add(stereo, "stereo");
  add(posed, "posed");
  return text;
}

MatcherTasks ParseMatcherTasks(std::string_view list) {
  MatcherTasks tasks{false, false, false};
  size_t begin = 0;
  while (begin <= list.size()) {
    const size_t end = std::min(list.find(',', begin), list.size());
    const std::string_view name = list.substr(begin, end - begin);
    if (name == "flow") {
      tasks.flow = true;
    } else if (name == "stereo") {
      tasks.stereo = true;
    } else if (name == "posed") {
      tasks.posed = true;
    } else {
      throw std::invalid_argument("unknown task '" + std::string(name) +
                                  "' (tasks: flow, stereo, posed)");
    }
    begin = end + 1;
  }
  return tasks;
}

std::span<const MatcherTaskRow> MatcherTaskTable() { return kMatcherTasks; }

MatcherTasks Matcher::Tasks() const {
  for (const MatcherTaskRow& row : kMatcherTasks)
    if (row.matcher == Name()) return row.tasks;
  return MatcherTasks{};
}

std::unique_ptr<Matcher> MakeDisMatcher(const DisMatcherOptions& options) {
  PANCONVERT_CHECK_MSG(options.preset >= cv::DISOpticalFlow::PRESET_ULTRAFAST &&
                           options.preset <= cv::DISOpticalFlow::PRESET_MEDIUM,
                       "DIS preset must be 0, 1 or 2, got " << options.preset);
  return std::make_unique<DisMatcher>(options);
}

std::unique_ptr<Matcher> MakeSgbmMatcher(const SgbmMatcherOptions& options) {
  PANCONVERT_CHECK_MSG(
      options.num_disparities > 0 && options.num_disparities % 16 == 0,
      "SGBM num_disparities must be a positive multiple of 16, got "
          << options.num_disparities);
  PANCONVERT_CHECK_MSG(
      options.block_size >= 1 && options.block_size % 2 == 1,
      "SGBM block_size must be odd and >= 1, got " << options.block_size);
  return std::make_unique<SgbmMatcher>(options);
}

std::unique_ptr<Matcher> MakeOnnxMatcher(std::span<const uint8_t> model_bytes,
                                         const OnnxMatcherOptions& options) {
  PANCONVERT_CHECK_MSG(
      options.size_multiple >= 1,
      "size_multiple must be >= 1, got " << options.size_multiple);
  PANCONVERT_CHECK_MSG(
      options.tile == 0 ||
          (options.tile > 0 && options.tile % options.size_multiple == 0),
      "tile must be 0 or a positive multiple of size_multiple ("
          << options.size_multiple << "), got " << options.tile);
  PANCONVERT_CHECK_MSG(
      options.tile == 0 ||
          (options.tile_overlap >= 0 && options.tile_overlap < options.tile),
      "tile_overlap must be in [0, tile), got " << options.tile_overlap);
  PANCONVERT_CHECK_MSG(
      std::isfinite(options.tile_sigma) && options.tile_sigma > 0.0,
      "tile_sigma must be finite and > 0, got " << options.tile_sigma);
  PANCONVERT_CHECK_MSG(std::isfinite(options.scale) && options.scale > 0.0 &&
                           options.scale <= 8.0,
                       "scale must be in (0, 8], got " << options.scale);
  PANCONVERT_CHECK_MSG(
      options.tasks.flow || options.tasks.stereo || options.tasks.posed,
      "the ONNX model must estimate at least one task");
  PANCONVERT_CHECK_MSG(!model_bytes.empty(), "the ONNX model is empty");
  cv::dnn::Net net;
  try {
    net = cv::dnn::readNetFromONNX(
        reinterpret_cast<const char*>(model_bytes.data()), model_bytes.size());
  } catch (const cv::Exception& e) {
    PANCONVERT_CHECK_MSG(
        false,
        "OpenCV " CV_VERSION " cannot load the ONNX model: " << e.what());
  }
  PANCONVERT_CHECK_MSG(!net.empty(),
                       "OpenCV " CV_VERSION
                       " loaded an empty network from the "
                       "ONNX model");
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  return std::make_unique<OnnxMatcher>(std::move(net), options);
}

}  // namespace panconvert
