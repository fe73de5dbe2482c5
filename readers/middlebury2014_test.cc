#include "readers/middlebury2014.h"

#include "evaluate/validation.h"
#include "formats/image.h"
#include "formats/test_util.h"
#include "readers/reader_test_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstdio>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::Choices;
using testing::ExpectFileError;
using testing::TestDir;

constexpr testing::ReaderOpener Open(&Middlebury2014Reader);

// Synth: 1 scene, both views. (a) converted flow = -d (l2r) / +d (r2l) of
// the stored PFM parsed here, bit for bit, valid iff finite; (b) against
// the exact ray-cast disparity: float32 rounding only (<= 1e-4 px); the
// occluded count equals mask value 128 pixels.
TEST(Middlebury2014, SynthConvertsToTheStoredAndTheExactDisparity) {
  const fs::path root = testing::CopyOfSynthTree(
      Middlebury2014Reader(), TestDir() / "MiddEval3", 4, 1);
  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 2u);
  const StereoRig rig{
      PinholeCamera::SquarePixels(741, 497, 999.421, 294.182, 252.932),
      SynthTrajectory(4, 0, 1)[0],
      0.193001};
  const Scene scene = MakeSynthScene(4);
  for (size_t i = 0; i < 2; ++i) {
    const bool left = i == 0;
    const Sample sample = source->Convert(i);
    const PlannedSample planned = source->Describe(i);
    EXPECT_EQ(planned.key,
              std::string("middlebury2014_q_synth0_") + (left ? "l2r" : "r2l"));
    EXPECT_EQ(sample.meta["reverse_key"],
              std::string("middlebury2014_q_synth0_") + (left ? "r2l" : "l2r"));
    EXPECT_EQ(sample.meta["split"], "training");
    EXPECT_EQ(sample.meta["role"], "evaluation");
    EXPECT_DOUBLE_EQ(sample.meta["baseline"].get<double>(), 0.193001);
    EXPECT_DOUBLE_EQ(sample.meta["focal_px"].get<double>(), 999.421);
    const cv::Mat stored =
        testing::ParsePfmIndependently(root / planned.source_paths[2]);
    ASSERT_EQ(stored.size(), sample.flow.flow.size());
    const StereoResult exact = StereoDisparity(
        scene, rig, left ? StereoReference::kLeft : StereoReference::kRight);
    const cv::Mat mask = cv::imread((root / planned.source_paths[4]).string(),
                                    cv::IMREAD_UNCHANGED);
    const testing::DisparityAgreement agreement =
        testing::CompareWithStoredDisparity(
            sample.flow, stored, exact.correspondence.flow, left, [](float d) {
              return std::isfinite(d);
            });
    EXPECT_EQ(agreement.mismatches, 0);
    EXPECT_EQ(cv::countNonZero((mask != 0) != (sample.flow.valid == kValid)), 0)
        << "valid iff the mask is not 0";
    EXPECT_GT(agreement.valid, stored.rows * stored.cols * 9 / 10);
    EXPECT_LE(agreement.max_exact_error, 1e-4)
        << "float32 of the exact disparity";
    EXPECT_EQ(sample.meta["occluded_pixels"], cv::countNonZero(mask == 128));
    EXPECT_GT(sample.meta["occluded_pixels"].get<int>(), 0);
  }
  // Enumeration options: --camera right = the r2l samples; the half and
  // full resolutions are other folders.
  EXPECT_EQ(testing::KeysOf(*Open(root, Choices().Camera("right"))),
            std::vector<std::string>{"middlebury2014_q_synth0_r2l"});
  ExpectFileError(
      [&] { Open(root, Choices().Pass("H")); }, root.string(), "no trainingH/");
  testing::ExpectLimitKeepsTheFirst(Middlebury2014Reader(), root, 1);
  // Without disp1GT.pfm: l2r only, no reverse_key.
  fs::remove(root / "trainingQ/Synth0/disp1GT.pfm");
  const auto left_only = Open(root);
  ASSERT_EQ(left_only->NumSamples(), 1u);
  EXPECT_FALSE(left_only->Convert(0).meta.contains("reverse_key"));

  // Bad input.
  const fs::path pfm = root / "trainingQ/Synth0/disp0GT.pfm";
  Bytes bytes = ReadFileBytes(pfm);
  bytes.resize(bytes.size() - 100);
  WriteFileBytes(pfm, bytes);
  ExpectFileError([&] { left_only->Convert(0); }, "disp0GT.pfm", "");
  fs::remove(root / "trainingQ/Synth0/calib.txt");
  ExpectFileError([&] { left_only->Convert(0); }, "", "");
  fs::remove(pfm);
  ExpectFileError([&] { Open(root); }, "trainingQ", "holds no <Scene>");
}

// The folder the MiddEval3 zips unzip in (their members are under
// MiddEval3/) is a root too: the same keys as the MiddEval3 folder, sources
// relative to the given root. A trainingQ/ of the root itself comes first.
TEST(Middlebury2014, FolderHoldingMiddEval3IsARoot) {
  const fs::path download = TestDir() / "download";
  const fs::path root = testing::CopyOfSynthTree(
      Middlebury2014Reader(), download / "MiddEval3", 4, 1);
  const auto direct = Open(root);
  const auto nested = Open(download);
  EXPECT_EQ(testing::KeysOf(*nested), testing::KeysOf(*direct));
  ASSERT_EQ(nested->NumSamples(), 2u);
  EXPECT_EQ(nested->Describe(0).source_paths[0],
            "MiddEval3/trainingQ/Synth0/im0.png");
  EXPECT_EQ(nested->Convert(0).flow.flow.size(),
            direct->Convert(0).flow.flow.size());
  // The root's own trainingQ/ wins (here empty of scenes: a FileError).
  fs::create_directories(download / "trainingQ");
  ExpectFileError([&] { Open(download); }, "trainingQ", "holds no <Scene>");
}

// The real Motorcycle (trainingQ) files of ../shared/realdata: flow = -d of
// an independent PFM parse bit for bit, valid iff finite; mask0nocc.png
// verified: 0 exactly where the disparity is unknown (7684 px), 128 =
// occluded (41515 px), 255 = non-occluded; shards validate by warping.
TEST(Middlebury2014, RealMotorcycleConvertsBitExactlyAndValidates) {
  PANCONVERT_REAL_SAMPLE(scene, "middlebury2014/trainingQ/Motorcycle");
  const fs::path root = TestDir() / "MiddEval3";
  fs::create_directories(root / "trainingQ/Motorcycle");
  for (const char* file :
       {"calib.txt", "disp0GT.pfm", "im0.png", "im1.png", "mask0nocc.png"}) {
    fs::copy_file(scene / file, root / "trainingQ/Motorcycle" / file);
  }
  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 1u) << "no disp1GT.pfm: l2r only";
  const Sample sample = source->Convert(0);
  EXPECT_EQ(sample.key, "middlebury2014_q_motorcycle_l2r");
  const cv::Mat stored = testing::ParsePfmIndependently(scene / "disp0GT.pfm");
  const cv::Mat mask =
      cv::imread((scene / "mask0nocc.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(stored.size(), cv::Size(741, 497));
  const testing::DisparityAgreement agreement =
      testing::CompareWithStoredDisparity(
          sample.flow, stored, cv::Mat(), true, [](float d) {
            return std::isfinite(d);
          });
  EXPECT_EQ(agreement.mismatches, 0);
  EXPECT_EQ(agreement.stored_invalid, 7684);
  // The mask is 0 exactly where the disparity is unknown (= invalid).
  EXPECT_EQ(cv::countNonZero((mask == 0) != (sample.flow.valid != kValid)), 0);
  EXPECT_EQ(sample.meta["occluded_pixels"], 41515);
  EXPECT_DOUBLE_EQ(sample.meta["doffs"].get<double>(), 32.778);
  EXPECT_DOUBLE_EQ(sample.meta["baseline"].get<double>(), 0.193001);
  EXPECT_EQ(sample.meta["K1"][0][2], 326.96);

  const fs::path out = root.parent_path() / "shards";
  testing::ConvertAndReadBack(*source, out);
  ValidationOptions validation;
  validation.threads = 2;
  const ValidationReport report = ValidateShards(out, validation);
  std::printf("%s", report.Text().c_str());
  ASSERT_EQ(report.datasets.size(), 1u);
  EXPECT_EQ(report.datasets[0].failed, 0u);
  EXPECT_EQ(report.datasets[0].passed, 1u);
}

}  // namespace
}  // namespace panconvert
