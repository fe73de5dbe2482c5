#include "evaluate/panel.h"

#include "core/warp.h"

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

namespace panconvert {
namespace {

struct Example {
  cv::Mat image0, image1;
  FlowField flow;
};

Example MakeExample() {
  cv::Mat noise(90, 120, CV_8UC3);
  cv::RNG rng(5);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
  Example e;
  cv::GaussianBlur(noise, e.image1, cv::Size(0, 0), 1.0);
  e.flow.flow = cv::Mat(90, 120, CV_32FC2, cv::Scalar(3.0f, -2.0f));
  cv::Mat as_float;
  e.image1.convertTo(as_float, CV_32FC3);
  const WarpResult warp = BackwardWarp(as_float, e.flow.flow);
  warp.image.convertTo(e.image0, CV_8UC3);
  e.flow.valid = warp.in_view.clone();
  e.flow.flow.setTo(cv::Scalar(0, 0), e.flow.valid == 0);
  return e;
}

TEST(PanelTest, LayoutHasSixTilesAndALegend) {
  const Example e = MakeExample();
  const ConventionCheck check = CheckConventions(e.image0, e.image1, e.flow);
  PanelOptions options;
  options.tile_width = 240;
  const cv::Mat panel =
      MakeSamplePanel(e.image0, e.image1, e.flow, check, "example", options);
  ASSERT_EQ(panel.type(), CV_8UC3);
  EXPECT_EQ(panel.cols, 3 * 240 + 16);
  // Two rows of 180-px tiles with captions, plus the legend.
  EXPECT_GT(panel.rows, 2 * 180 + 100);
  // The first tile shows img0 (scaled by 2, nearest neighbour) below its
  // caption.
  const cv::Vec3b shown = panel.at<cv::Vec3b>(4 + 26 + 2 * 40, 4 + 2 * 50);
  EXPECT_EQ(shown, e.image0.at<cv::Vec3b>(40, 50));
}

TEST(PanelTest, PredictionWithGroundTruthAddsTheEndPointErrorRow) {
  const Example e = MakeExample();
  const ConventionCheck check = CheckConventions(e.image0, e.image1, e.flow);
  PanelOptions options;
  options.tile_width = 240;
  const cv::Mat plain =
      MakeSamplePanel(e.image0, e.image1, e.flow, check, "gt", options);
  options.predicted_flow = true;
  const std::vector<std::string> predicted_tiles = SamplePanelTiles(options);
  ASSERT_EQ(predicted_tiles.size(), 6u);
  EXPECT_EQ(predicted_tiles[2].rfind("predicted flow", 0), 0u);
  EXPECT_EQ(SamplePanelTiles(PanelOptions{})[2].rfind("GT flow", 0), 0u);

  // The ground truth is the flow minus (3, 4) px: EPE 5 wherever both are
  // valid.
  FlowField truth{e.flow.flow.clone(), e.flow.valid.clone()};
  truth.flow -= cv::Scalar(3.0f, 4.0f);
  truth.valid(cv::Rect(0, 0, 10, 90)).setTo(0);
  options.ground_truth = truth;
  const cv::Mat with_epe =
      MakeSamplePanel(e.image0, e.image1, e.flow, check, "pred", options);
  EXPECT_EQ(with_epe.cols, plain.cols);
  // One more row of 180-px tiles with its caption, and a gap.
  EXPECT_EQ(with_epe.rows, plain.rows + 180 + 26 + 4);
  EXPECT_EQ(SamplePanelTiles(options).size(), 7u);

  const EndPointError epe = ComputeEndPointError(e.flow, truth);
  cv::Mat both;
  cv::bitwise_and(e.flow.valid, truth.valid, both);
  EXPECT_EQ(epe.pixels, cv::countNonZero(both));
  EXPECT_EQ(epe.gt_pixels, cv::countNonZero(truth.valid));
  EXPECT_NEAR(epe.mean, 5.0, 1e-5);
  EXPECT_EQ(epe.scale_px, 5.0);
  EXPECT_TRUE(std::isnan(epe.map.at<float>(45, 5)));  // GT invalid there
  EXPECT_NEAR(epe.map.at<float>(45, 60), 5.0f, 1e-5f);

  FlowField small{cv::Mat(10, 10, CV_32FC2), cv::Mat(10, 10, CV_8UC1)};
  EXPECT_THROW(ComputeEndPointError(e.flow, small), std::invalid_argument);
  options.ground_truth = small;
  EXPECT_THROW(
      MakeSamplePanel(e.image0, e.image1, e.flow, check, "pred", options),
      std::invalid_argument);
}

TEST(PanelTest, ErrorColoursAndBadInput) {
  cv::Mat error = (cv::Mat_<float>(1, 3) << 0.0f, 10.0f, NAN);
  const cv::Mat colour = ErrorToColor(error, 0.5);
  EXPECT_EQ(colour.at<cv::Vec3b>(0, 2), cv::Vec3b(128, 128, 128));
  EXPECT_NE(colour.at<cv::Vec3b>(0, 0), colour.at<cv::Vec3b>(0, 1));
  EXPECT_THROW(ErrorToColor(error, 0.0), std::invalid_argument);
  const Example e = MakeExample();
  ConventionCheck empty;
  EXPECT_THROW(MakeSamplePanel(e.image0, e.image1, e.flow, empty, "x"),
               std::invalid_argument);
}

}  // namespace
}  // namespace panconvert
