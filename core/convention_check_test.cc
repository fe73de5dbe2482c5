#include "core/convention_check.h"

#include "core/warp.h"

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

namespace panconvert {
namespace {

// An exact pair: img1 is a smooth random texture T, img0(p) = T(p + F(p))
// with an affine F (translation, rotation, zoom); a rectangle of img0 is
// replaced by other content and marked invalid (an "occluder").
struct Pair {
  cv::Mat image0, image1;
  FlowField flow;
  cv::Mat dense_flow;  // F everywhere, also on the occluder
  cv::Rect occluder{120, 80, 100, 80};
};

Pair MakePair() {
  const int width = 320, height = 240;
  cv::Mat noise(height, width, CV_32FC1);
  cv::RNG rng(7);
  rng.fill(noise, cv::RNG::UNIFORM, 0.0, 255.0);
  cv::Mat texture;
  cv::GaussianBlur(noise, texture, cv::Size(0, 0), 1.2);
  cv::normalize(texture, texture, 20.0, 235.0, cv::NORM_MINMAX);
  Pair pair;
  pair.dense_flow = cv::Mat(height, width, CV_32FC2);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const double dx = x - 160.0, dy = y - 120.0;
      pair.dense_flow.at<cv::Vec2f>(y, x) =
          cv::Vec2f(static_cast<float>(4.3 + 0.02 * dx - 0.03 * dy),
                    static_cast<float>(-2.6 + 0.03 * dx + 0.02 * dy));
    }
  }
  const WarpResult warp = BackwardWarp(texture, pair.dense_flow);
  warp.image.convertTo(pair.image0, CV_8UC1);
  // Brightness differs between the cameras.
  texture.convertTo(pair.image1, CV_8UC1, 0.8, 25.0);
  cv::Mat other(pair.occluder.size(), CV_8UC1);
  rng.fill(other, cv::RNG::UNIFORM, 0, 255);
  other.copyTo(pair.image0(pair.occluder));
  pair.flow.valid = warp.in_view.clone();
  pair.flow.valid(pair.occluder).setTo(0);
  pair.flow.flow = pair.dense_flow.clone();
  pair.flow.flow.setTo(cv::Scalar(0, 0), pair.flow.valid == 0);
  return pair;
}

const AlternativeResult& Find(const ConventionCheck& check, Alternative a) {
  for (const AlternativeResult& r : check.alternatives)
    if (r.alternative == a) return r;
  throw std::logic_error("missing alternative");
}

TEST(ConventionCheckTest, ExactGroundTruthPasses) {
  const Pair pair = MakePair();
  const ConventionCheck check =
      CheckConventions(pair.image0, pair.image1, pair.flow);
  EXPECT_EQ(check.verdict, Verdict::kPass) << check.reason;
  ASSERT_EQ(check.alternatives.size(), kAllAlternatives.size());
  for (const AlternativeResult& r : check.alternatives) {
    EXPECT_EQ(r.verdict, Verdict::kPass)
        << AlternativeName(r.alternative) << " ratio " << r.ratio << " "
        << r.reason;
  }
  EXPECT_LT(check.gt_error, 0.05);
  EXPECT_NEAR(check.median_flow_px, 5.0, 1.5);
}

// Each injected mistake is caught and named.
TEST(ConventionCheckTest, InjectedConventionErrorsAreNamed) {
  const Pair pair = MakePair();
  struct Case {
    Alternative injected;
    Alternative expected;  // the alternative that undoes it
  };
  const Case cases[] = {
      {Alternative::kUSignFlipped, Alternative::kUSignFlipped},
      {Alternative::kVSignFlipped, Alternative::kVSignFlipped},
      {Alternative::kUvSwapped, Alternative::kUvSwapped},
      {Alternative::kHalfPixelPlus, Alternative::kHalfPixelMinus},
      {Alternative::kHalfPixelMinus, Alternative::kHalfPixelPlus},
      {Alternative::kScaleTimesTwo, Alternative::kScaleHalf},
      {Alternative::kScaleHalf, Alternative::kScaleTimesTwo},
  };
  for (const Case& c : cases) {
    FlowField wrong = pair.flow;
    wrong.flow = AlternativeFlow(pair.flow.flow, c.injected);
    wrong.flow.setTo(cv::Scalar(0, 0), wrong.valid == 0);
    const ConventionCheck check =
        CheckConventions(pair.image0, pair.image1, wrong);
    EXPECT_EQ(check.verdict, Verdict::kFail) << AlternativeName(c.injected);
    ASSERT_TRUE(check.most_likely.has_value()) << AlternativeName(c.injected);
    EXPECT_EQ(*check.most_likely, c.expected)
        << "injected " << AlternativeName(c.injected) << ", named "
        << AlternativeName(*check.most_likely);
  }
}

TEST(ConventionCheckTest, NegatedDirectionIsNamed) {
  const Pair pair = MakePair();
  // A reverse flow negated onto img0's grid: -F.
  FlowField wrong = pair.flow;
  wrong.flow = -pair.flow.flow;
  const ConventionCheck check =
      CheckConventions(pair.image0, pair.image1, wrong);
  EXPECT_EQ(check.verdict, Verdict::kFail);
  ASSERT_TRUE(check.most_likely.has_value());
  EXPECT_EQ(*check.most_likely, Alternative::kNegated)
      << AlternativeName(*check.most_likely);
}

TEST(ConventionCheckTest, ReversedFieldIsNamed) {
  // The true img1 -> img0 field of a translation by t is -t on img1's grid;
  // stored for img0 -> img1, reading it as the reverse flow explains the
  // pair exactly.
  const Pair pair = MakePair();
  cv::Mat texture;
  pair.image1.convertTo(texture, CV_32FC1);
  FlowField forward;
  forward.flow = cv::Mat(pair.image1.size(), CV_32FC2, cv::Scalar(5.0f, 3.0f));
  const WarpResult warp = BackwardWarp(texture, forward.flow);
  // img0(p) = T(p + t): img1 = T is img0 moved by +t. The reverse field on
  // img1's grid is -t; stored as is, where img0 -> img1 needs +t.
  FlowField wrong;
  wrong.flow = cv::Mat(pair.image1.size(), CV_32FC2, cv::Scalar(-5.0f, -3.0f));
  wrong.valid = cv::Mat(pair.image1.size(), CV_8UC1, cv::Scalar(255));
  const ConventionCheck check = CheckConventions(warp.image, texture, wrong);
  EXPECT_EQ(check.verdict, Verdict::kFail);
  ASSERT_TRUE(check.most_likely.has_value());
  // For a pure translation the reversed reading and the negation coincide.
  EXPECT_TRUE(*check.most_likely == Alternative::kReversed ||
              *check.most_likely == Alternative::kNegated)
      << AlternativeName(*check.most_likely);
}

TEST(ConventionCheckTest, InvertedMaskIsNamed) {
  const Pair pair = MakePair();
  FlowField wrong;
  wrong.valid = pair.flow.valid == 0;
  wrong.flow = pair.dense_flow.clone();
  wrong.flow.setTo(cv::Scalar(0, 0), wrong.valid == 0);
  const ConventionCheck check =
      CheckConventions(pair.image0, pair.image1, wrong);
  EXPECT_EQ(check.verdict, Verdict::kFail) << check.reason;
  ASSERT_TRUE(check.most_likely.has_value());
  EXPECT_EQ(*check.most_likely, Alternative::kMaskInverted)
      << AlternativeName(*check.most_likely);
}

// Sparse GT (lidar-like: 1 pixel in 3 valid, scattered): its invalid pixels
// are gaps the nearest valid flow fills well, so the mask test must not
// claim the mask is inverted; the coarse alternatives still decide.
TEST(ConventionCheckTest, SparseMaskLeavesMaskTestUndecided) {
  const Pair pair = MakePair();
  FlowField sparse;
  sparse.valid = pair.flow.valid.clone();
  cv::RNG rng(3);
  for (int y = 0; y < sparse.valid.rows; ++y) {
    for (int x = 0; x < sparse.valid.cols; ++x) {
      if (rng.uniform(0, 3) != 0) sparse.valid.at<uint8_t>(y, x) = 0;
    }
  }
  sparse.flow = pair.dense_flow.clone();
  sparse.flow.setTo(cv::Scalar(0, 0), sparse.valid == 0);
  const ConventionCheck check =
      CheckConventions(pair.image0, pair.image1, sparse);
  const AlternativeResult& mask = Find(check, Alternative::kMaskInverted);
  EXPECT_EQ(mask.verdict, Verdict::kUndecided);
  EXPECT_NE(mask.reason.find("sparse mask"), std::string::npos) << mask.reason;
  EXPECT_EQ(check.verdict, Verdict::kPass) << check.reason;
}

TEST(ConventionCheckTest, SmallFlowIsUndecided) {
  // An exact pair with a 0.22 px motion: too small to vouch for, and the
  // sign, swap and scale alternatives move it by less than 0.5 px.
  const Pair pair = MakePair();
  cv::Mat texture;
  pair.image1.convertTo(texture, CV_32FC1);
  FlowField flow;
  flow.flow = cv::Mat(texture.size(), CV_32FC2, cv::Scalar(0.2f, 0.1f));
  const WarpResult warp = BackwardWarp(texture, flow.flow);
  flow.valid = warp.in_view.clone();
  flow.flow.setTo(cv::Scalar(0, 0), flow.valid == 0);
  const ConventionCheck check = CheckConventions(warp.image, texture, flow);
  EXPECT_EQ(check.verdict, Verdict::kUndecided) << check.reason;
  EXPECT_FALSE(Find(check, Alternative::kUSignFlipped).tested);
  EXPECT_FALSE(Find(check, Alternative::kZeroFlow).tested);
}

TEST(ConventionCheckTest, StereoLeavesVTestsUndecided) {
  // Pure horizontal flow: v flip and swap do not move v, v flip is undecided.
  Pair pair = MakePair();
  cv::Mat noise(120, 160, CV_32FC1);
  cv::RNG rng(3);
  rng.fill(noise, cv::RNG::UNIFORM, 0.0, 255.0);
  cv::Mat texture;
  cv::GaussianBlur(noise, texture, cv::Size(0, 0), 1.2);
  FlowField flow;
  flow.flow = cv::Mat(120, 160, CV_32FC2, cv::Scalar(-6.0f, 0.0f));
  const WarpResult warp = BackwardWarp(texture, flow.flow);
  flow.valid = warp.in_view.clone();
  flow.flow.setTo(cv::Scalar(0, 0), flow.valid == 0);
  const ConventionCheck check = CheckConventions(warp.image, texture, flow);
  EXPECT_EQ(check.verdict, Verdict::kPass) << check.reason;
  EXPECT_EQ(Find(check, Alternative::kVSignFlipped).verdict,
            Verdict::kUndecided);
  EXPECT_EQ(Find(check, Alternative::kUvSwapped).verdict, Verdict::kPass);
}

TEST(ConventionCheckTest, RejectsBadInput) {
  const Pair pair = MakePair();
  FlowField bad = pair.flow;
  bad.flow = cv::Mat(10, 10, CV_32FC2, cv::Scalar(0, 0));
  EXPECT_THROW(CheckConventions(pair.image0, pair.image1, bad),
               std::invalid_argument);
  ConventionCheckOptions options;
  options.margin = 0.9;
  EXPECT_THROW(CheckConventions(pair.image0, pair.image1, pair.flow, options),
               std::invalid_argument);
}

}  // namespace
}  // namespace panconvert
