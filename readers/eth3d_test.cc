#include "readers/eth3d.h"

#include "formats/image.h"
#include "formats/test_util.h"
#include "readers/reader_test_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cmath>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::Choices;
using testing::ExpectFileError;
using testing::TestDir;

constexpr testing::ReaderOpener Open(&Eth3dReader);

// Synth (2 scenes): flow = -d of the stored PFM parsed here, bit for bit,
// valid iff finite; exact geometry within float32 rounding (<= 1e-4 px);
// grey images kept as shipped.
TEST(Eth3d, SynthConvertsToTheStoredAndTheExactDisparity) {
  const fs::path root =
      testing::CopyOfSynthTree(Eth3dReader(), TestDir() / "eth3d", 6, 2);
  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 2u);
  const Scene scene = MakeSynthScene(6);
  for (size_t i = 0; i < 2; ++i) {
    const Sample sample = source->Convert(i);
    const PlannedSample planned = source->Describe(i);
    EXPECT_EQ(planned.key, "eth3d_synth_" + std::to_string(i) + "_l2r");
    EXPECT_EQ(
        planned.source_paths[2],
        "two_view_training_gt/synth_" + std::to_string(i) + "/disp0GT.pfm");
    EXPECT_EQ(sample.meta["split"], "training");
    EXPECT_EQ(sample.meta["role"], "evaluation");
    EXPECT_EQ(sample.meta["scene"], "synth_" + std::to_string(i));
    EXPECT_FALSE(sample.meta.contains("reverse_key"));
    EXPECT_EQ(sample.image0, ReadFileBytes(root / planned.source_paths[0]));
    EXPECT_EQ(cv::imread((root / planned.source_paths[0]).string(),
                         cv::IMREAD_UNCHANGED)
                  .channels(),
              1);
    const StereoRig rig{
        PinholeCamera::SquarePixels(752, 480, 540.0, 375.5, 239.5),
        SynthTrajectory(6, static_cast<int>(i), 1)[0],
        0.06};
    const StereoResult exact =
        StereoDisparity(scene, rig, StereoReference::kLeft);
    const cv::Mat stored =
        testing::ParsePfmIndependently(root / planned.source_paths[2]);
    ASSERT_EQ(stored.size(), sample.flow.flow.size());
    const testing::DisparityAgreement agreement =
        testing::CompareWithStoredDisparity(
            sample.flow, stored, exact.correspondence.flow, true, [](float d) {
              return std::isfinite(d);
            });
    EXPECT_EQ(agreement.mismatches, 0);
    EXPECT_GT(agreement.valid, stored.rows * stored.cols * 9 / 10);
    EXPECT_LE(agreement.max_exact_error, 1e-4);
    EXPECT_EQ(sample.meta["nonoccluded_pixels"], cv::countNonZero(exact.valid));
  }
}

// ETH3D's own conventions: one camera (left reference), one pass, the GT
// beside the images as well as in two_view_training_gt/, the layout error.
TEST(Eth3d, OptionsGroundTruthPlacesAndBadInput) {
  const fs::path root =
      testing::CopyOfSynthTree(Eth3dReader(), TestDir() / "eth3d", 6, 2);
  testing::ExpectLimitKeepsTheFirst(Eth3dReader(), root, 1);
  EXPECT_THROW(Open(root, Choices().Camera("right")), std::invalid_argument);
  EXPECT_THROW(Open(root, Choices().Pass("Q")), std::invalid_argument);
  // GT beside the images is accepted.
  fs::rename(root / "two_view_training_gt/synth_0/disp0GT.pfm",
             root / "two_view_training/synth_0/disp0GT.pfm");
  const auto moved = Open(root);
  ASSERT_EQ(moved->NumSamples(), 2u);
  EXPECT_EQ(moved->Describe(0).source_paths[2],
            "two_view_training/synth_0/disp0GT.pfm");
  const fs::path pfm = root / "two_view_training/synth_0/disp0GT.pfm";
  Bytes bytes = ReadFileBytes(pfm);
  bytes.resize(bytes.size() / 2);
  WriteFileBytes(pfm, bytes);
  ExpectFileError([&] { moved->Convert(0); }, "disp0GT.pfm", "");
  fs::remove(root / "two_view_training/synth_1/im1.png");
  ExpectFileError([&] { moved->Convert(1); }, "im1.png", "");
  ExpectFileError([&] { Open(root / "two_view_training"); },
                  "two_view_training",
                  "no two_view_training/");
}

}  // namespace
}  // namespace panconvert
