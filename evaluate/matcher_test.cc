#include "evaluate/matcher.h"

#include "core/metrics.h"

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <numbers>
#include <stdexcept>
#include <string>
#include <unistd.h>
#include <vector>

namespace panconvert {
namespace {

// A smooth non-periodic texture: a fixed sum of oriented sinusoids (periods
// 9-60 px), in [0, 255]. Analytic, so a warped image is sampled exactly.
double Texture(double x, double y) {
  static constexpr double kWaves[][4] = {
      // frequency (cycles / px), angle (rad), phase, amplitude
      {1.0 / 9.0, 0.3, 0.1, 18},
      {1.0 / 13.0, 1.2, 2.0, 22},
      {1.0 / 17.0, 2.1, 4.0, 26},
      {1.0 / 23.0, 2.9, 1.3, 22},
      {1.0 / 31.0, 0.8, 5.1, 20},
      {1.0 / 41.0, 1.9, 0.7, 18},
      {1.0 / 60.0, 2.5, 3.3, 14},
      {1.0 / 11.0, 0.05, 2.7, 16},
      {1.0 / 15.0, 1.6, 4.4, 16},
  };
  double value = 128.0;
  for (const auto& w : kWaves) {
    const double k = 2.0 * std::numbers::pi * w[0];
    value += 0.5 * w[3] *
             std::sin(k * (x * std::cos(w[1]) + y * std::sin(w[1])) + w[2]);
  }
  return std::clamp(value, 0.0, 255.0);
}

// BGR image with pixel (x, y) = texture at map(x, y) (one gray level shared by
// the channels, scaled per channel so the colour channels differ).
template <class Map>
cv::Mat RenderTexture(int width, int height, Map map) {
  cv::Mat image(height, width, CV_8UC3);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const auto [sx, sy] = map(x, y);
      const double t = Texture(sx, sy);
      image.at<cv::Vec3b>(y, x) =
          cv::Vec3b(cv::saturate_cast<uint8_t>(t),
                    cv::saturate_cast<uint8_t>(0.8 * t),
                    cv::saturate_cast<uint8_t>(0.6 * t + 40));
    }
  }
  return image;
}

cv::Mat RandomImage(int width, int height, uint64_t seed) {
  cv::Mat image(height, width, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(image, cv::RNG::UNIFORM, 0, 256);
  return image;
}

TEST(Matcher, RejectsBadImagesAndOptions) {
  const auto dis = MakeDisMatcher();
  const cv::Mat image = RandomImage(32, 24, 1);
  EXPECT_THROW(dis->Match(cv::Mat(), image), std::invalid_argument);
  EXPECT_THROW(dis->Match(image, RandomImage(33, 24, 2)),
               std::invalid_argument);
  cv::Mat gray;
  cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  EXPECT_THROW(dis->Match(gray, gray), std::invalid_argument);
  EXPECT_THROW(MakeDisMatcher({.preset = 3}), std::invalid_argument);
  EXPECT_THROW(MakeSgbmMatcher({.num_disparities = 40}), std::invalid_argument);
  EXPECT_THROW(MakeSgbmMatcher({.block_size = 4}), std::invalid_argument);
  const std::vector<uint8_t> garbage(100, 7);
  EXPECT_THROW(MakeOnnxMatcher(garbage), std::invalid_argument);
  EXPECT_THROW(MakeOnnxMatcher({}), std::invalid_argument);
  EXPECT_EQ(MakeDisMatcher()->Name(), "dis");
  EXPECT_EQ(MakeSgbmMatcher()->Name(), "sgbm");
}

TEST(Matcher, TasksFollowTheTable) {
  const MatcherTasks all;
  const MatcherTasks stereo_only{false, true, false};
  EXPECT_EQ(MakeDisMatcher()->Tasks(), all);
  EXPECT_EQ(MakeSgbmMatcher()->Tasks(), stereo_only);
  EXPECT_TRUE(stereo_only.Estimates("stereo"));
  EXPECT_FALSE(stereo_only.Estimates("flow"));
  EXPECT_FALSE(stereo_only.Estimates("posed"));
  // An unknown task is a bare pair with a flow: what "flow" says.
  EXPECT_FALSE(stereo_only.Estimates(""));
  EXPECT_TRUE(all.Estimates("something"));
  EXPECT_EQ(stereo_only.ToString(), "stereo");
  EXPECT_EQ(all.ToString(), "flow, stereo, posed");
  ASSERT_EQ(MatcherTaskTable().size(), 3u);
  for (const MatcherTaskRow& row : MatcherTaskTable())
    EXPECT_FALSE(row.why.empty()) << row.matcher;

  EXPECT_EQ(ParseMatcherTasks("posed,flow"), (MatcherTasks{true, false, true}));
  EXPECT_EQ(ParseMatcherTasks("stereo"), stereo_only);
  EXPECT_THROW(ParseMatcherTasks(""), std::invalid_argument);
  EXPECT_THROW(ParseMatcherTasks("flow,"), std::invalid_argument);
  EXPECT_THROW(ParseMatcherTasks("depth"), std::invalid_argument);
}

// DIS on an analytic texture moved by a known affine flow: a 1 % zoom about
// the image centre plus a (2.6, -1.4) px shift.
TEST(Matcher, DisRecoversAffineFlowOnTexturedPair) {
  const int width = 320, height = 240;
  const double zoom = 1.01, cx = 160.0, cy = 120.0, tx = 2.6, ty = -1.4;
  // p1 = c + zoom (p0 - c) + t, so img1(q) = texture((q - c - t) / zoom + c).
  const cv::Mat img0 = RenderTexture(width, height, [](int x, int y) {
    return std::pair<double, double>(x, y);
  });
  const cv::Mat img1 = RenderTexture(width, height, [&](int x, int y) {
    return std::pair<double, double>((x - cx - tx) / zoom + cx,
                                     (y - cy - ty) / zoom + cy);
  });
  cv::Mat gt(height, width, CV_32FC2);
  cv::Mat mask(height, width, CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      gt.at<cv::Vec2f>(y, x) =
          cv::Vec2f(static_cast<float>((zoom - 1.0) * (x - cx) + tx),
                    static_cast<float>((zoom - 1.0) * (y - cy) + ty));
      // Evaluate away from the border, where targets may leave the view.
      if (x >= 8 && y >= 8 && x < width - 8 && y < height - 8) {
        mask.at<uint8_t>(y, x) = 255;
      }
    }
  }
  for (int preset : {1, 2}) {
    const FlowField flow =
        MakeDisMatcher({.preset = preset})->Match(img0, img1);
    ASSERT_EQ(flow.flow.size(), img0.size());
    EXPECT_EQ(cv::countNonZero(flow.valid), width * height);
    const FlowMetrics m = EvaluateFlow(flow.flow, gt, mask);
    // Documented bounds (docs/inference.md): EPE < 0.25 px (FAST, measured
    // 0.12) and < 0.08 px (MEDIUM, measured 0.030); no more than 1 % of the
    // pixels off by more than 1 px (measured 0).
    EXPECT_LT(m.epe, preset == 1 ? 0.25 : 0.08) << "preset " << preset;
    EXPECT_LT(m.outlier_1px, 0.01) << "preset " << preset;
    std::cout << "DIS preset " << preset << ": EPE " << m.epe << " px, >1px "
              << m.outlier_1px << "\n";
  }
}

// SGBM on a rectified pair with two fronto-parallel planes (disparity 14 px
// on the left half of the left image, 22 px on the right half).
TEST(Matcher, SgbmRecoversDisparityInBothReferences) {
  const int width = 320, height = 200;
  auto disparity_at_left = [&](double x_left) {
    return x_left < width / 2 ? 14.0 : 22.0;
  };
  const cv::Mat left = RenderTexture(width, height, [](int x, int y) {
    return std::pair<double, double>(x, y);
  });
  // The right image sees the left pixel x_l at x_r = x_l - d. Inverted per
  // pixel: x_l = x_r + 22 where that lands on the near plane (which then
  // occludes the far one), else x_r + 14.
  const cv::Mat right = RenderTexture(width, height, [&](int x, int y) {
    const double x_left = x + 22.0 >= width / 2 ? x + 22.0 : x + 14.0;
    return std::pair<double, double>(x_left, y);
  });

  const SgbmMatcherOptions options{.num_disparities = 32, .block_size = 5};
  const FlowField left_ref = MakeSgbmMatcher(options)->Match(left, right);
  int checked = 0, good = 0;
  for (int y = 0; y < height; ++y) {
    for (int x = 40; x < width; ++x) {
      if (std::abs(x - width / 2) < 12) continue;  // edge and occlusion
      if (left_ref.valid.at<uint8_t>(y, x) == 0) continue;
      ++checked;
      const cv::Vec2f f = left_ref.flow.at<cv::Vec2f>(y, x);
      EXPECT_EQ(f[1], 0.0f);
      if (std::abs(f[0] + disparity_at_left(x)) <= 0.5) ++good;
    }
  }
  EXPECT_GT(checked, 0.9 * (width - 56) * height);
  EXPECT_GT(good, 0.97 * checked);

  // Right reference: img0 = right view, flow = (+d, 0) with d of the right
  // pixel (x_r + d = x_l).
  SgbmMatcherOptions right_options = options;
  right_options.reference = StereoSide::kRightReference;
  const FlowField right_ref =
      MakeSgbmMatcher(right_options)->Match(right, left);
  checked = good = 0;
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width - 40; ++x) {
      const double expected = x + 22.0 >= width / 2 ? 22.0 : 14.0;
      if (std::abs(x + expected - width / 2) < 10) continue;
      if (right_ref.valid.at<uint8_t>(y, x) == 0) continue;
      ++checked;
      if (std::abs(right_ref.flow.at<cv::Vec2f>(y, x)[0] - expected) <= 0.5) {
        ++good;
      }
    }
  }
  EXPECT_GT(checked, 0.85 * (width - 60) * height);
  EXPECT_GT(good, 0.97 * checked);
}

// ------------------------------------------------------------------ ONNX

// Writes the test networks with Debian's python3-onnx. Each is a known
// function of its inputs (comments in the script).
constexpr const char* kModelScript = R"PY(
import sys
try:
    import numpy as np
    import onnx
    from onnx import TensorProto, helper, numpy_helper
except ImportError as e:
    print("missing python module:", e)
    sys.exit(77)

out = sys.argv[1]

def io(name, channels):
    return helper.make_tensor_value_info(name, TensorProto.FLOAT, [1, channels, "H", "W"])

def save(name, nodes, initializers, opset, channels_out=2):
    graph = helper.make_graph(nodes, name, [io("image0", 3), io("image1", 3)],
                              [io("flow", channels_out)], initializers)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)])
    model.ir_version = 7 if opset < 16 else 8
    onnx.checker.check_model(model)
    onnx.save(model, f"{out}/{name}.onnx")

# Channels of Concat(image0, image1): 0-2 = R0 G0 B0, 3-5 = R1 G1 B1.
# pixelwise: u = R0 - G1, v = 0.5 B0 + 0.25 R1 - 3.
w = np.zeros((2, 6, 1, 1), np.float32)
w[0, 0] = 1.0; w[0, 4] = -1.0; w[1, 2] = 0.5; w[1, 3] = 0.25
b = np.array([0.0, -3.0], np.float32)
concat = helper.make_node("Concat", ["image0", "image1"], ["both"], axis=1)
save("pixelwise", [concat, helper.make_node("Conv", ["both", "w", "b"], ["flow"], kernel_shape=[1, 1])],
     [numpy_helper.from_array(w, "w"), numpy_helper.from_array(b, "b")], 13)

# stencil (3x3, zero padding 1): u = R0(x+1, y) - R0(x-1, y), v = G1(x, y+1) - G1(x, y).
w = np.zeros((2, 6, 3, 3), np.float32)
w[0, 0, 1, 2] = 1.0; w[0, 0, 1, 0] = -1.0; w[1, 4, 2, 1] = 1.0; w[1, 4, 1, 1] = -1.0
save("stencil", [concat, helper.make_node("Conv", ["both", "w"], ["flow"], kernel_shape=[3, 3], pads=[1, 1, 1, 1])],
     [numpy_helper.from_array(w, "w")], 13)

# three channels out: breaks the output contract.
w = np.zeros((3, 6, 1, 1), np.float32); w[:, 0] = 1.0
save("three_channels", [concat, helper.make_node("Conv", ["both", "w"], ["flow"], kernel_shape=[1, 1])],
     [numpy_helper.from_array(w, "w")], 13, channels_out=3)

# GridSample (opset 16), the warp RAFT-like networks export: flow = first two
# channels of image1 sampled at a grid built from image0.
nodes = [
    helper.make_node("Slice", ["image0", "starts", "ends", "axes"], ["two"]),
    helper.make_node("Transpose", ["two"], ["grid"], perm=[0, 2, 3, 1]),
    helper.make_node("GridSample", ["image1", "grid"], ["sampled"], align_corners=1),
    helper.make_node("Slice", ["sampled", "starts", "ends", "axes"], ["flow"]),
]
inits = [numpy_helper.from_array(np.array([0], np.int64), "starts"),
         numpy_helper.from_array(np.array([2], np.int64), "ends"),
         numpy_helper.from_array(np.array([1], np.int64), "axes")]
save("grid_sample", nodes, inits, 16)
print("ok")
)PY";

class OnnxMatcherTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::filesystem::temp_directory_path() /
           ("panconvert_matcher_onnx_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir_);
    if (!std::filesystem::exists("/usr/bin/python3")) {
      skip_reason_ = "/usr/bin/python3 is absent";
      return;
    }
    const std::filesystem::path script = dir_ / "make_models.py";
    std::ofstream(script) << kModelScript;
    const std::string command = "/usr/bin/python3 " + script.string() + " " +
                                dir_.string() + " > " +
                                (dir_ / "log.txt").string() + " 2>&1";
    const int status = std::system(command.c_str());
    if (status != 0) {
      std::ifstream log(dir_ / "log.txt");
      skip_reason_ = "model generation failed (python3-onnx absent?): " +
                     std::string(std::istreambuf_iterator<char>(log), {});
    }
  }
  static void TearDownTestSuite() { std::filesystem::remove_all(dir_); }

  void SetUp() override {
    if (!skip_reason_.empty()) GTEST_SKIP() << skip_reason_;
  }

  static std::vector<uint8_t> Model(const std::string& name) {
    std::ifstream in(dir_ / (name + ".onnx"), std::ios::binary);
    return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
  }

  static inline std::filesystem::path dir_;
  static inline std::string skip_reason_;
};

// pixelwise.onnx: u = R0 - G1, v = 0.5 B0 + 0.25 R1 - 3 (BGR storage: R is
// channel 2, G 1, B 0). Exactly representable in float32.
cv::Vec2f PixelwiseFlow(const cv::Vec3b& p0, const cv::Vec3b& p1) {
  return cv::Vec2f(static_cast<float>(p0[2]) - static_cast<float>(p1[1]),
                   0.5f * p0[0] + 0.25f * p1[2] - 3.0f);
}

void ExpectPixelwise(const FlowField& flow,
                     const cv::Mat& img0,
                     const cv::Mat& img1) {
  ASSERT_EQ(flow.flow.size(), img0.size());
  EXPECT_EQ(cv::countNonZero(flow.valid), img0.total());
  int mismatches = 0;
  for (int y = 0; y < img0.rows; ++y) {
    for (int x = 0; x < img0.cols; ++x) {
      const cv::Vec2f expected =
          PixelwiseFlow(img0.at<cv::Vec3b>(y, x), img1.at<cv::Vec3b>(y, x));
      const cv::Vec2f got = flow.flow.at<cv::Vec2f>(y, x);
      if (got != expected && ++mismatches <= 5) {
        ADD_FAILURE() << "(" << x << ", " << y << "): " << got
                      << " != " << expected;
      }
    }
  }
  EXPECT_EQ(mismatches, 0);
}

OnnxMatcherOptions Options(int size_multiple,
                           int tile,
                           int tile_overlap,
                           double tile_sigma = 0.05) {
  OnnxMatcherOptions options;
  options.size_multiple = size_multiple;
  options.tile = tile;
  options.tile_overlap = tile_overlap;
  options.tile_sigma = tile_sigma;
  return options;
}

TEST_F(OnnxMatcherTest, PixelwiseNetworkIsExactWithPadding) {
  const auto matcher = MakeOnnxMatcher(Model("pixelwise"));
  EXPECT_EQ(matcher->Name(), "onnx");
  EXPECT_EQ(matcher->Tasks(), MatcherTasks{});
  OnnxMatcherOptions flow_only;
  flow_only.tasks = ParseMatcherTasks("flow");
  EXPECT_EQ(MakeOnnxMatcher(Model("pixelwise"), flow_only)->Tasks(),
            flow_only.tasks);
  const cv::Mat img0 = RandomImage(61, 45, 3), img1 = RandomImage(61, 45, 4);
  ExpectPixelwise(matcher->Match(img0, img1), img0, img1);
}

// Tiles are blended with weights; a per-pixel network gives the same value
// in every tile, so the blend must return it exactly.
TEST_F(OnnxMatcherTest, PixelwiseNetworkIsExactWithTiling) {
  const cv::Mat img0 = RandomImage(150, 110, 5),
                img1 = RandomImage(150, 110, 6);
  ExpectPixelwise(MakeOnnxMatcher(Model("pixelwise"), Options(8, 64, 32))
                      ->Match(img0, img1),
                  img0,
                  img1);
  // PanMatch's defaults on an image larger than one tile (600 x 460 padded
  // to 600 x 464: 2 x 2 windows).
  const cv::Mat big0 = RandomImage(600, 460, 7),
                big1 = RandomImage(600, 460, 8);
  ExpectPixelwise(MakeOnnxMatcher(Model("pixelwise"), Options(8, 448, 224))
                      ->Match(big0, big1),
                  big0,
                  big1);
}

// stencil.onnx reads neighbours: u = R0(x+1) - R0(x-1), v = G1(y+1) - G1(y).
// On a 61 x 45 image (padded to 64 x 48: 1 column / row before, 2 after) the
// neighbours outside the image come from the edge-replicated padding, so
// the expected output clamps the neighbour coordinates; a wrong crop offset,
// zero or mirrored padding all change it.
TEST_F(OnnxMatcherTest, StencilNetworkSeesEdgeReplicatedPaddingAndIsCropped) {
  const cv::Mat img0 = RandomImage(61, 45, 9), img1 = RandomImage(61, 45, 10);
  const FlowField flow = MakeOnnxMatcher(Model("stencil"))->Match(img0, img1);
  ASSERT_EQ(flow.flow.size(), img0.size());
  auto r0 = [&](int x, int y) {
    return static_cast<float>(
        img0.at<cv::Vec3b>(y, std::clamp(x, 0, img0.cols - 1))[2]);
  };
  auto g1 = [&](int x, int y) {
    return static_cast<float>(
        img1.at<cv::Vec3b>(std::clamp(y, 0, img1.rows - 1), x)[1]);
  };
  int mismatches = 0;
  for (int y = 0; y < img0.rows; ++y) {
    for (int x = 0; x < img0.cols; ++x) {
      const cv::Vec2f expected(r0(x + 1, y) - r0(x - 1, y),
                               g1(x, y + 1) - g1(x, y));
      const cv::Vec2f got = flow.flow.at<cv::Vec2f>(y, x);
      if (got != expected && ++mismatches <= 5) {
        ADD_FAILURE() << "(" << x << ", " << y << "): " << got
                      << " != " << expected;
      }
    }
  }
  EXPECT_EQ(mismatches, 0);
}

// scale = 0.5: the network runs on 40 x 30 images and its flow comes back at
// 80 x 60 with u, v doubled. Constant colours make the network's output
// constant (u' = R0 - G1 = 60, v' = 0.5 B0 + 0.25 R1 - 3 = 35), so the result
// is (120, 70) everywhere, up to the float rounding of bilinear resizing.
TEST_F(OnnxMatcherTest, ResizedInferenceScalesTheFlowBack) {
  OnnxMatcherOptions options;
  options.scale = 0.5;
  const cv::Mat img0(60, 80, CV_8UC3, cv::Scalar(60, 0, 100));  // B G R
  const cv::Mat img1(60, 80, CV_8UC3, cv::Scalar(0, 40, 32));
  const FlowField flow =
      MakeOnnxMatcher(Model("pixelwise"), options)->Match(img0, img1);
  ASSERT_EQ(flow.flow.size(), img0.size());
  EXPECT_EQ(cv::countNonZero(flow.valid), img0.total());
  double max_error = 0.0;
  for (int y = 0; y < img0.rows; ++y) {
    for (int x = 0; x < img0.cols; ++x) {
      const cv::Vec2f f = flow.flow.at<cv::Vec2f>(y, x);
      max_error =
          std::max({max_error, std::abs(f[0] - 120.0), std::abs(f[1] - 70.0)});
    }
  }
  EXPECT_LT(max_error, 1e-4);
  options.scale = 0.0;
  EXPECT_THROW(MakeOnnxMatcher(Model("pixelwise"), options),
               std::invalid_argument);
}

TEST_F(OnnxMatcherTest, RejectsOutputOfTheWrongShape) {
  const auto matcher = MakeOnnxMatcher(Model("three_channels"));
  const cv::Mat image = RandomImage(32, 24, 11);
  try {
    matcher->Match(image, image);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("expected CV_32F (1, 2, 24, 32)"),
              std::string::npos)
        << e.what();
  }
}

TEST_F(OnnxMatcherTest, RejectsBadOptions) {
  const std::vector<uint8_t> model = Model("pixelwise");
  EXPECT_THROW(MakeOnnxMatcher(model, Options(0, 0, 0)), std::invalid_argument);
  EXPECT_THROW(MakeOnnxMatcher(model, Options(8, 100, 0)),
               std::invalid_argument);
  EXPECT_THROW(MakeOnnxMatcher(model, Options(8, 64, 64)),
               std::invalid_argument);
  EXPECT_THROW(MakeOnnxMatcher(model, Options(8, 64, 32, 0.0)),
               std::invalid_argument);
  OnnxMatcherOptions no_task;
  no_task.tasks = MatcherTasks{false, false, false};
  EXPECT_THROW(MakeOnnxMatcher(model, no_task), std::invalid_argument);
}

// docs/inference.md: OpenCV 4.6's ONNX importer has no GridSample (opset 16),
// the warping operator of RAFT-style exports. The error names the operator.
TEST_F(OnnxMatcherTest, GridSampleIsNotSupportedByThisOpenCV) {
  try {
    MakeOnnxMatcher(Model("grid_sample"));
    ADD_FAILURE() << "OpenCV " CV_VERSION
                     " loaded a GridSample network: update docs/inference.md";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("GridSample"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace panconvert
