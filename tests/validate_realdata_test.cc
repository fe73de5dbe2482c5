// Validation by warping on real samples (../shared/realdata, SOURCES.md):
// KITTI 2015 stereo and flow, Middlebury 2014, FlyingThings3D disparity,
// FlyingChairs, TartanAir flow. Small shards are built from them; their ground
// truth must pass, and each wrong convention injected into a copy must fail
// and be named. Skips with a message when the folder is absent.

#include "core/convention_check.h"
#include "core/disparity.h"
#include "evaluate/validation.h"
#include "formats/array.h"
#include "formats/flo.h"
#include "formats/image.h"
#include "formats/npy.h"
#include "formats/pfm.h"
#include "formats/png16.h"
#include "formats/test_util.h"
#include "pipeline/sample_list_source.h"
#include "pipeline/shard_pipeline.h"
#include "readers/reader.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <filesystem>
#include <iostream>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

struct RealPair {
  std::string dataset;
  std::string task;
  SampleImage image0, image1;
  FlowField flow;
  // The field wherever the dataset defines one (also at pixels its mask
  // excludes, e.g. occluded ones), for the inverted-mask injection; empty
  // when the dataset has no values outside its mask.
  cv::Mat dense_flow;
};

// A crop of both images and the flow with the same window: flow values are
// unchanged (a common offset cancels), targets leaving the crop of img1 are
// simply out of view. Keeps the test fast.
cv::Mat CropImage(const SampleImage& image, const cv::Rect& roi) {
  cv::Mat decoded = DecodeImage(image.bytes, "image", cv::IMREAD_COLOR);
  return decoded(roi).clone();
}

Sample ToSample(const RealPair& pair,
                const std::string& key,
                const cv::Rect& roi,
                const FlowField& flow) {
  Sample sample;
  sample.key = key;
  sample.image0 = EncodePng(CropImage(pair.image0, roi));
  sample.image1 = EncodePng(CropImage(pair.image1, roi));
  sample.flow.flow = flow.flow(roi).clone();
  sample.flow.valid = flow.valid(roi).clone();
  sample.flow.flow.setTo(cv::Scalar(0, 0), sample.flow.valid == 0);
  sample.meta = {{"dataset", pair.dataset}, {"task", pair.task}, {"key", key}};
  return sample;
}

FlowField StereoFlow(const cv::Mat& disparity, const cv::Mat& keep) {
  FlowField flow = DisparityToFlow(disparity, StereoReference::kLeft);
  if (!keep.empty()) {
    flow.valid &= keep;
    flow.flow.setTo(cv::Scalar(0, 0), flow.valid == 0);
  }
  return flow;
}

cv::Mat DenseStereoFlow(const cv::Mat& disparity) {
  cv::Mat flow(disparity.size(), CV_32FC2, cv::Scalar(0, 0));
  for (int y = 0; y < disparity.rows; ++y)
    for (int x = 0; x < disparity.cols; ++x) {
      const float d = disparity.at<float>(y, x);
      if (std::isfinite(d)) flow.at<cv::Vec2f>(y, x) = cv::Vec2f(-d, 0.0f);
    }
  return flow;
}

// The real pairs, each with a crop window (both images, same window).
struct Case {
  RealPair pair;
  cv::Rect roi;
};

std::vector<Case> LoadRealPairs(const fs::path& root) {
  std::vector<Case> cases;
  const auto has = [&](const char* rel) { return fs::exists(root / rel); };
  if (has("kitti2015/training/disp_occ_0/000046_10.png")) {
    Case c;
    c.pair.dataset = "kitti2015_stereo";
    c.pair.task = "stereo";
    c.pair.image0 =
        ReadSampleImage(root / "kitti2015/training/image_2/000046_10.png");
    c.pair.image1 =
        ReadSampleImage(root / "kitti2015/training/image_3/000046_10.png");
    const ScalarField d = ReadKittiDisparityPng(
        root / "kitti2015/training/disp_occ_0/000046_10.png");
    cv::Mat disparity = d.values.clone();
    disparity.setTo(0, d.valid == 0);
    c.pair.flow = StereoFlow(disparity, cv::Mat());
    c.roi = cv::Rect(380, 135, 480, 240);  // where the lidar GT lies
    cases.push_back(c);
  }
  if (has("kitti2015_flow/flow_gt.png")) {
    Case c;
    c.pair.dataset = "kitti2015_flow";
    c.pair.task = "flow";
    c.pair.image0 = ReadSampleImage(root / "kitti2015_flow/frame1.png");
    c.pair.image1 = ReadSampleImage(root / "kitti2015_flow/frame2.png");
    c.pair.flow = ReadKittiFlowPng(root / "kitti2015_flow/flow_gt.png");
    c.roi = cv::Rect(380, 135, 480, 240);
    cases.push_back(c);
  }
  if (has("middlebury2014/trainingQ/Motorcycle/disp0GT.pfm")) {
    const fs::path dir = root / "middlebury2014/trainingQ/Motorcycle";
    Case c;
    c.pair.dataset = "middlebury2014";
    c.pair.task = "stereo";
    c.pair.image0 = ReadSampleImage(dir / "im0.png");
    c.pair.image1 = ReadSampleImage(dir / "im1.png");
    const cv::Mat disparity = ReadPfm(dir / "disp0GT.pfm").data;
    // mask0nocc: 255 non-occluded, 128 occluded, 0 unknown.
    const cv::Mat nocc = ReadImage(dir / "mask0nocc.png", cv::IMREAD_GRAYSCALE);
    c.pair.flow = StereoFlow(disparity, nocc == 255);
    c.pair.dense_flow = DenseStereoFlow(disparity);
    c.roi = cv::Rect(150, 80, 448, 320);
    cases.push_back(c);
  }
  if (has("sceneflow/disparity/left/A-0032-0006.pfm")) {
    Case c;
    c.pair.dataset = "flyingthings3d";
    c.pair.task = "stereo";
    c.pair.image0 =
        ReadSampleImage(root / "sceneflow/RGB_cleanpass/left/A-0032-0006.png");
    c.pair.image1 =
        ReadSampleImage(root / "sceneflow/RGB_cleanpass/right/A-0032-0006.png");
    const cv::Mat disparity =
        ReadPfm(root / "sceneflow/disparity/left/A-0032-0006.pfm").data;
    // Occlusion mask: nonzero = occluded in the right view.
    const cv::Mat occluded =
        ReadImage(root / "sceneflow/occlusion/left/A-0032-0006.png",
                  cv::IMREAD_GRAYSCALE);
    c.pair.flow = StereoFlow(disparity, occluded == 0);
    c.pair.dense_flow = DenseStereoFlow(disparity);
    c.roi = cv::Rect(250, 100, 448, 320);
    cases.push_back(c);
  }
  if (has("flyingchairs/0000000-gt.flo")) {
    Case c;
    c.pair.dataset = "flyingchairs";
    c.pair.task = "flow";
    c.pair.image0 = ReadSampleImage(root / "flyingchairs/0000000-img0.ppm");
    c.pair.image1 = ReadSampleImage(root / "flyingchairs/0000000-img1.ppm");
    c.pair.flow = ReadFlo(root / "flyingchairs/0000000-gt.flo");
    c.roi = cv::Rect(64, 48, 384, 288);
    cases.push_back(c);
  }
  if (has("tartanair/flow/000380_000381_flow.npy")) {
    Case c;
    c.pair.dataset = "tartanair";
    c.pair.task = "flow";
    c.pair.image0 =
        ReadSampleImage(root / "tartanair/image_left/000380_left.png");
    c.pair.image1 =
        ReadSampleImage(root / "tartanair/image_left/000381_left.png");
    const fs::path path = root / "tartanair/flow/000380_000381_flow.npy";
    c.pair.flow.flow = ArrayToMat(ReadNpy(path), path, CV_32F);
    c.pair.flow.valid =
        cv::Mat(c.pair.flow.flow.size(), CV_8UC1, cv::Scalar(255));
    c.roi = cv::Rect(128, 96, 384, 288);
    cases.push_back(c);
  }
  return cases;
}

class ValidateRealDataTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const fs::path root = ::panconvert::testing::RealDataDir();
    if (root.empty() || !fs::exists(root)) return;
    cases_ = new std::vector<Case>(LoadRealPairs(root));
    dir_ = fs::temp_directory_path() /
           ("panconvert_validate_realdata_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    std::vector<Sample> samples;
    for (const Case& c : *cases_)
      samples.push_back(ToSample(c.pair, c.pair.dataset, c.roi, c.pair.flow));
    WriteSampleShards(std::move(samples), dir_);
  }
  static void TearDownTestSuite() {
    if (!dir_.empty()) fs::remove_all(dir_);
    delete cases_;
    cases_ = nullptr;
  }
  void SetUp() override {
    if (cases_ == nullptr || cases_->empty())
      GTEST_SKIP() << "../shared/realdata is absent: no real samples to check";
  }
  static std::vector<Case>* cases_;
  static fs::path dir_;
};
std::vector<Case>* ValidateRealDataTest::cases_ = nullptr;
fs::path ValidateRealDataTest::dir_;

TEST_F(ValidateRealDataTest, GroundTruthPassesPerDataset) {
  ValidationOptions options;
  options.threads = 2;
  const ValidationReport report = ValidateShards(dir_, options);
  std::cout << report.Text();
  ASSERT_EQ(report.datasets.size(), cases_->size());
  for (const DatasetValidation& d : report.datasets) {
    EXPECT_EQ(d.verdict, Verdict::kPass) << d.name << ": " << d.verdict_text;
  }
  for (const SampleValidation& s : report.samples) {
    for (const AlternativeResult& r : s.check.alternatives)
      EXPECT_NE(r.verdict, Verdict::kFail)
          << s.key << " " << AlternativeName(r.alternative) << " " << r.ratio;
  }
  EXPECT_FALSE(report.any_failed());
}

// Each injected convention error fails and is named. Injections that leave
// the field unchanged are skipped: for stereo v = 0, so "v flipped" is the
// GT itself and -F is the same field as "u flipped" (the synthetic test
// stores a true reverse field on img1's grid, named "reversed"). For flow,
// -F (a reverse flow negated onto img0's grid) must be named "negated";
// "mask inverted" needs values outside the mask (Middlebury, FlyingThings:
// dense disparity) and must fail and be named where the GT's own mask test
// passed clearly (Middlebury); on FlyingThings the occlusion bands are thin
// and the nearest-valid fill of an inverted mask mixes foreground and
// background, so the band comparison gives about 1: there it must not pass. A
// half-pixel injection must fail where the GT's own test against that shift
// passed; where the GT's test was undecided (KITTI stereo: its lidar GT sits
// 0.25 px from the photometric optimum) the injection must at least not pass.
TEST_F(ValidateRealDataTest, InjectedConventionErrorsAreNamed) {
  const ShardSamples shards(dir_);
  for (const Case& c : *cases_) {
    const Sample stored = shards.GetSample(c.pair.dataset);
    const DecodedPair images = DecodeSampleImages(stored);
    const FlowField& gt = stored.flow;
    const ConventionCheck gt_check =
        CheckConventions(images.image0, images.image1, gt);
    const auto gt_passed = [&](Alternative a) {
      for (const AlternativeResult& r : gt_check.alternatives)
        if (r.alternative == a) return r.verdict == Verdict::kPass;
      return false;
    };
    struct Injection {
      std::string name;
      FlowField flow;
      Alternative expected;
      Alternative injected;
    };
    std::vector<Injection> injections;
    const auto flow_injection = [&](Alternative injected,
                                    Alternative expected) {
      FlowField wrong{AlternativeFlow(gt.flow, injected), gt.valid.clone()};
      wrong.flow.setTo(cv::Scalar(0, 0), wrong.valid == 0);
      injections.push_back(
          {std::string(AlternativeName(injected)), wrong, expected, injected});
    };
    flow_injection(Alternative::kUSignFlipped, Alternative::kUSignFlipped);
    if (c.pair.task == "flow") {
      flow_injection(Alternative::kVSignFlipped, Alternative::kVSignFlipped);
    }
    flow_injection(Alternative::kUvSwapped, Alternative::kUvSwapped);
    flow_injection(Alternative::kHalfPixelPlus, Alternative::kHalfPixelMinus);
    flow_injection(Alternative::kHalfPixelMinus, Alternative::kHalfPixelPlus);
    flow_injection(Alternative::kScaleTimesTwo, Alternative::kScaleHalf);
    flow_injection(Alternative::kScaleHalf, Alternative::kScaleTimesTwo);
    if (c.pair.task == "flow") {
      FlowField wrong{-gt.flow, gt.valid.clone()};
      injections.push_back({"reversed (-F)",
                            wrong,
                            Alternative::kNegated,
                            Alternative::kNegated});
    }
    if (!c.pair.dense_flow.empty()) {
      FlowField wrong;
      wrong.valid = gt.valid == 0;
      wrong.flow = c.pair.dense_flow(c.roi).clone();
      wrong.flow.setTo(cv::Scalar(0, 0), wrong.valid == 0);
      injections.push_back({"mask inverted",
                            wrong,
                            Alternative::kMaskInverted,
                            Alternative::kMaskInverted});
    }
    for (const Injection& injection : injections) {
      const ConventionCheck check =
          CheckConventions(images.image0, images.image1, injection.flow);
      std::cout << c.pair.dataset << " with " << injection.name << ": "
                << VerdictName(check.verdict) << ", " << check.reason;
      for (const AlternativeResult& r : check.alternatives)
        if (r.alternative == injection.expected)
          std::cout << "; ratio of " << AlternativeName(r.alternative) << " "
                    << r.ratio;
      std::cout << "\n";
      const bool mask_undecidable =
          injection.injected == Alternative::kMaskInverted &&
          c.pair.dataset == "flyingthings3d";
      if ((IsFineTest(injection.injected) && !gt_passed(injection.injected)) ||
          mask_undecidable) {
        EXPECT_NE(check.verdict, Verdict::kPass)
            << c.pair.dataset << " with " << injection.name;
        continue;
      }
      EXPECT_EQ(check.verdict, Verdict::kFail)
          << c.pair.dataset << " with " << injection.name << ": "
          << check.reason;
      if (!check.most_likely) continue;
      // -F is both "negated" and, up to the change of grid, "reversed":
      // either names the wrong direction.
      const bool direction = injection.expected == Alternative::kNegated &&
                             *check.most_likely == Alternative::kReversed;
      if (direction) continue;
      EXPECT_EQ(*check.most_likely, injection.expected)
          << c.pair.dataset << " with " << injection.name << " named "
          << AlternativeName(*check.most_likely) << " (" << check.reason << ")";
    }
  }
}

}  // namespace
}  // namespace panconvert
