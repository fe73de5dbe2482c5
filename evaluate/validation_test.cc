#include "evaluate/validation.h"

#include "core/convention_check.h"
#include "formats/image.h"
#include "formats/test_util.h"
#include "pipeline/sample_list_source.h"
#include "pipeline/shard_pipeline.h"
#include "synth/ray_caster.h"

#include <gtest/gtest.h>

#include <chrono>
#include <ctime>
#include <filesystem>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

Sample MakeSample(const std::string& key,
                  const std::string& dataset,
                  const std::string& task,
                  const cv::Mat& image0,
                  const cv::Mat& image1,
                  FlowField flow,
                  const std::string& reverse_key = "") {
  Sample sample;
  sample.key = key;
  sample.image0 = EncodePng(image0);
  sample.image1 = EncodePng(image1);
  flow.flow.setTo(cv::Scalar(0, 0), flow.valid == 0);
  sample.flow = flow;
  sample.meta = {{"dataset", dataset}, {"task", task}, {"key", key}};
  if (!reverse_key.empty()) sample.meta["reverse_key"] = reverse_key;
  return sample;
}

FlowField ToField(const CorrespondenceResult& c) {
  return FlowField{c.MaskedFlow(), c.valid.clone()};
}

// Exact ground truth from the ray caster: a posed pair in both directions,
// a left-reference stereo pair, and copies of the posed pair with each wrong
// convention injected, one dataset per injection.
struct SyntheticShards {
  fs::path dir;
  std::map<std::string, std::string> expected;  // dataset -> alternative id
};

// Copies of the A -> B pair, each with one wrong convention injected, one
// dataset per injection; `expected` gets the alternative each should name.
void AddInjectedSamples(const CorrespondenceResult& ab,
                        const CorrespondenceResult& ba,
                        const cv::Mat& image_a,
                        const cv::Mat& image_b,
                        std::vector<Sample>& samples,
                        std::map<std::string, std::string>& expected) {
  const FlowField gt = ToField(ab);
  const struct {
    Alternative injected;
    Alternative expected;
  } flow_cases[] = {
      {Alternative::kUSignFlipped, Alternative::kUSignFlipped},
      {Alternative::kVSignFlipped, Alternative::kVSignFlipped},
      {Alternative::kUvSwapped, Alternative::kUvSwapped},
      {Alternative::kHalfPixelPlus, Alternative::kHalfPixelMinus},
      {Alternative::kHalfPixelMinus, Alternative::kHalfPixelPlus},
      {Alternative::kScaleTimesTwo, Alternative::kScaleHalf},
      {Alternative::kScaleHalf, Alternative::kScaleTimesTwo},
  };
  for (const auto& c : flow_cases) {
    const std::string name = "inject_" + std::string(AlternativeId(c.injected));
    FlowField wrong{AlternativeFlow(gt.flow, c.injected), gt.valid.clone()};
    samples.push_back(
        MakeSample(name + "_ab", name, "flow", image_a, image_b, wrong));
    expected[name] = AlternativeId(c.expected);
  }
  // Wrong direction: the B -> A field stored for A -> B.
  samples.push_back(MakeSample("inject_reversed_ab",
                               "inject_reversed",
                               "flow",
                               image_a,
                               image_b,
                               ToField(ba)));
  expected["inject_reversed"] = AlternativeId(Alternative::kReversed);
  // Inverted mask: the exact geometric flow kept where the mask was 0.
  FlowField wrong;
  wrong.valid = gt.valid == 0;
  ab.flow.convertTo(wrong.flow, CV_32FC2);
  samples.push_back(MakeSample("inject_mask_ab",
                               "inject_mask_inverted",
                               "flow",
                               image_a,
                               image_b,
                               wrong));
  expected["inject_mask_inverted"] = AlternativeId(Alternative::kMaskInverted);
}

SyntheticShards MakeSyntheticShards(const fs::path& dir,
                                    int width,
                                    int height,
                                    bool injections = true) {
  const Scene scene = MakeDemoScene();
  PinholeCamera k;
  k.width = width;
  k.height = height;
  k.fx = k.fy = 1.0 * width;
  k.cx = (width - 1) / 2.0;
  k.cy = (height - 1) / 2.0;
  const RayCastCamera cam_a(
      k, LookAt(Vector3d(0.0, -3.0, -1.5), Vector3d(0.0, 0.0, 2.0)));
  const RayCastCamera cam_b(
      k, LookAt(Vector3d(0.25, -2.8, -1.2), Vector3d(0.1, -0.1, 2.0)));
  const cv::Mat image_a = Render(scene, cam_a).image;
  const cv::Mat image_b = Render(scene, cam_b).image;
  const CorrespondenceResult ab = Correspondence(scene, cam_a, cam_b);
  const CorrespondenceResult ba = Correspondence(scene, cam_b, cam_a);

  StereoRig rig{k, cam_a.cam_from_world(), 0.15};
  const StereoResult stereo =
      StereoDisparity(scene, rig, StereoReference::kLeft);
  const cv::Mat right = Render(scene, rig.Right()).image;

  std::vector<Sample> samples;
  samples.push_back(MakeSample(
      "pair_ab", "synth", "flow", image_a, image_b, ToField(ab), "pair_ba"));
  samples.push_back(MakeSample(
      "pair_ba", "synth", "flow", image_b, image_a, ToField(ba), "pair_ab"));
  samples.push_back(MakeSample("stereo_left",
                               "synth",
                               "stereo",
                               image_a,
                               right,
                               ToField(stereo.correspondence)));

  SyntheticShards out;
  out.dir = dir;
  if (injections) {
    AddInjectedSamples(ab, ba, image_a, image_b, samples, out.expected);
  }
  WriteSampleShards(std::move(samples), dir, 5);
  return out;
}

class ValidationTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() /
           ("panconvert_validation_test_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    shards_ = new SyntheticShards(MakeSyntheticShards(dir_, 320, 240));
    report_ = new ValidationReport(ValidateShards(dir_, {}));
  }
  static void TearDownTestSuite() {
    delete report_;
    delete shards_;
    fs::remove_all(dir_);
  }
  static const DatasetValidation& Dataset(const std::string& name) {
    for (const DatasetValidation& d : report_->datasets)
      if (d.name == name) return d;
    throw std::logic_error("no dataset " + name);
  }
  static fs::path dir_;
  static SyntheticShards* shards_;
  static ValidationReport* report_;
};
fs::path ValidationTest::dir_;
SyntheticShards* ValidationTest::shards_ = nullptr;
ValidationReport* ValidationTest::report_ = nullptr;

TEST_F(ValidationTest, ExactGroundTruthPasses) {
  const DatasetValidation& synth = Dataset("synth");
  EXPECT_EQ(synth.verdict, Verdict::kPass) << synth.verdict_text;
  EXPECT_EQ(synth.checked, 3u);
  EXPECT_EQ(synth.passed, 3u);
  for (const SampleValidation& s : report_->samples) {
    if (s.dataset != "synth") continue;
    EXPECT_EQ(s.check.verdict, Verdict::kPass)
        << s.key << ": " << s.check.reason;
    for (const AlternativeResult& r : s.check.alternatives)
      EXPECT_NE(r.verdict, Verdict::kFail)
          << s.key << " " << AlternativeName(r.alternative) << " " << r.ratio;
  }
  for (const auto& [id, ratio] : synth.median_ratios) {
    EXPECT_GT(ratio, 1.0) << id;
  }
}

TEST_F(ValidationTest, ForwardBackwardConsistencyOfPairs) {
  const DatasetValidation& synth = Dataset("synth");
  EXPECT_EQ(synth.fb_pairs, 2u);
  // Exact GT: pixels visible in both views are consistent except where
  // bilinear sampling of B straddles a depth edge (about 1 %).
  EXPECT_GT(synth.fb_consistent_fraction, 0.98);
}

TEST_F(ValidationTest, EachInjectedConventionIsNamed) {
  ASSERT_EQ(shards_->expected.size(), 9u);
  for (const auto& [name, expected] : shards_->expected) {
    const DatasetValidation& d = Dataset(name);
    EXPECT_EQ(d.verdict, Verdict::kFail) << name << ": " << d.verdict_text;
    ASSERT_EQ(d.named_failures.size(), 1u) << name;
    EXPECT_EQ(d.named_failures.begin()->first, expected)
        << name << ": " << d.verdict_text;
  }
  EXPECT_TRUE(report_->any_failed());
}

TEST_F(ValidationTest, JsonTextAndSampling) {
  const nlohmann::json j = report_->ToJson();
  EXPECT_FALSE(j.at("ok").get<bool>());
  EXPECT_EQ(j.at("datasets").size(), report_->datasets.size());
  EXPECT_NE(report_->Text().find("u sign flipped in 100 % of failing samples"),
            std::string::npos)
      << report_->Text();
  ValidationOptions options;
  options.samples_per_dataset = 1;
  options.seed = 3;
  const ValidationReport sampled = ValidateShards(dir_, options);
  for (const DatasetValidation& d : sampled.datasets) EXPECT_EQ(d.checked, 1u);
  const ValidationReport again = ValidateShards(dir_, options);
  ASSERT_EQ(again.samples.size(), sampled.samples.size());
  for (size_t i = 0; i < again.samples.size(); ++i)
    EXPECT_EQ(again.samples[i].key, sampled.samples[i].key);
}

TEST(ValidationPredictionTest, PredictedFlowIsNamed) {
  EXPECT_EQ(PredictingMatcher({{"dataset", "x"}}), "");
  EXPECT_EQ(
      PredictingMatcher(
          {{"prediction", {{"matcher", "dis"}, {"model_sha256", nullptr}}}}),
      "dis");
  EXPECT_EQ(PredictingMatcher({{"prediction", nullptr}}), "");
  ValidationReport report;
  report.samples.resize(2);
  EXPECT_EQ(report.FlowSource(), "ground truth");
  EXPECT_EQ(report.Text().find("predicted"), std::string::npos);
  report.samples[0].predicted_by = "sgbm";
  EXPECT_EQ(report.FlowSource(), "mixed");
  report.samples[1].predicted_by = "sgbm";
  EXPECT_EQ(report.FlowSource(), "predicted");
  EXPECT_EQ(report.PredictionMatchers(), std::vector<std::string>{"sgbm"});
  EXPECT_EQ(report.Text().rfind("checking predicted flow (matcher sgbm, 2 of "
                                "2 samples)",
                                0),
            0u);
  EXPECT_EQ(report.ToJson()["flow"], "predicted");
}

TEST_F(ValidationTest, HtmlReportWithPanels) {
  const fs::path out = dir_.string() + "_report";
  fs::remove_all(out);
  WriteValidationReport(*report_, ShardSamples(dir_), out);
  EXPECT_TRUE(fs::exists(out / "index.html"));
  EXPECT_TRUE(fs::exists(out / "panels" / "pair_ab.png"));
  const cv::Mat panel = ReadImage(out / "panels" / "pair_ab.png");
  EXPECT_GT(panel.cols, 3 * 320);
  fs::remove_all(out);
}

TEST_F(ValidationTest, SingleShardFileAndMissingInput) {
  fs::path tar;
  for (const auto& entry : fs::directory_iterator(dir_))
    if (entry.path().extension() == ".tar") tar = entry.path();
  ASSERT_FALSE(tar.empty());
  const ShardSamples samples(tar);
  EXPECT_GT(samples.keys().size(), 0u);
  EXPECT_THROW(ShardSamples(dir_ / "nope"), FileError);
  EXPECT_THROW(samples.GetSample("no_such_key"), FileError);
}

TEST_F(ValidationTest, CorpusOfTwoDatasetsAndNearestKeys) {
  // The same shards as two datasets of a corpus: keys would repeat, which is
  // refused; one dataset alone validates per dataset with one line each.
  const fs::path corpus = dir_.string() + "_corpus";
  fs::remove_all(corpus);
  fs::create_directories(corpus);
  fs::copy(dir_, corpus / "a");
  fs::copy(dir_, corpus / "b");
  EXPECT_THROW(ShardSamples{corpus}, FileError);
  fs::remove_all(corpus / "b");
  const ShardSamples samples(corpus);
  EXPECT_EQ(samples.target().kind, ShardTargetKind::kCorpus);
  EXPECT_EQ(samples.keys(), ShardSamples(dir_).keys());
  ValidationOptions options;
  options.samples_per_dataset = 1;
  const ValidationReport report = ValidateShards(corpus, options);
  EXPECT_EQ(report.target_kind, ShardTargetKind::kCorpus);
  const std::string summary = report.Summary();
  EXPECT_EQ(
      static_cast<size_t>(std::count(summary.begin(), summary.end(), '\n')),
      report.datasets.size() + 1)
      << summary;
  EXPECT_NE(summary.find("synth: pass - checked 1 of 3"), std::string::npos)
      << summary;
  const std::string key = samples.keys().front();
  try {
    (void)samples.GetSample(key + "x");
    ADD_FAILURE() << "no error";
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find("nearest keys: " + key),
              std::string::npos)
        << e.what();
  }
  fs::remove_all(corpus);
}

TEST(ValidationSpeedTest, ReportsSamplesPerSecondAt640x480) {
  const fs::path dir =
      fs::temp_directory_path() /
      ("panconvert_validation_speed_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  MakeSyntheticShards(dir, 640, 480, /*injections=*/false);
  ValidationOptions options;
  options.threads = 1;
  const std::clock_t cpu_start = std::clock();
  const ValidationReport report = ValidateShards(dir, options);
  const double cpu_seconds =
      static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
  const double rate =
      static_cast<double>(report.samples.size()) / report.seconds;
  // Wall time depends on the machine's load; CPU time is the work.
  std::cout << "validate: " << report.samples.size()
            << " samples at 640x480 in " << report.seconds << " s wall, "
            << cpu_seconds << " s CPU: " << rate << " samples/s wall, "
            << report.samples.size() / cpu_seconds
            << " samples/s per CPU second (1 thread)\n";
  // No bar on the rate: a timed unit test measures the machine (this one
  // runs under ASan in CI too); the number above is for the log.
  EXPECT_FALSE(report.any_failed());
  fs::remove_all(dir);
}

}  // namespace
}  // namespace panconvert
