#include "readers/autoflow.h"

#include "formats/file_error.h"
#include "formats/test_util.h"
#include "readers/reader_test_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>

#include <cmath>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::Choices;
using testing::ExpectFileError;
using testing::TestDir;

constexpr uint64_t kSeed = 5;

fs::path Synth(const fs::path& dir, int pairs = 3) {
  return testing::CopyOfSynthTree(
      AutoFlowReader(), dir / "AutoFlow", kSeed, pairs);
}

constexpr testing::ReaderOpener Open(&AutoFlowReader);

// The synthetic pair i: SynthTrajectory(seed, i, 2) with the generator's
// camera (576 x 448, f = 500, centre (287.5, 223.5)) and motion.
CorrespondenceResult ExactFlow(int i) {
  const PinholeCamera pinhole =
      PinholeCamera::SquarePixels(576, 448, 500.0, 287.5, 223.5);
  SynthTrajectoryOptions motion;
  motion.step = 0.12;
  motion.turn_degrees = 1.5;
  const std::vector<Rigid3d> poses = SynthTrajectory(kSeed, i, 2, motion);
  return Correspondence(MakeSynthScene(kSeed),
                        RayCastCamera(pinhole, poses[0]),
                        RayCastCamera(pinhole, poses[1]));
}

// Converted flow == the stored float32 .flo bit for bit (the only
// quantisation is float32: |error| vs the exact geometry <= 1e-4 px), on every
// pixel with a surface in front of camera 1; no-surface pixels (stored as
// unknown 1e10) are invalid.
TEST(AutoFlow, FlowMatchesStoredValuesAndExactGeometry) {
  const fs::path root = Synth(TestDir());
  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 3u);
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const Sample sample = source->Convert(i);
    const std::vector<std::string> paths = sample.meta["sources"];
    const cv::Mat stored = testing::ParseFloIndependently(root / paths[2]);
    ASSERT_FALSE(stored.empty()) << paths[2];
    const std::string name = fs::path(paths[2]).parent_path().filename();
    const int pair = std::stoi(name.substr(name.rfind('_') + 1)) - 1;
    const CorrespondenceResult exact = ExactFlow(pair);
    double max_stored = 0.0, max_exact = 0.0;
    int mismatched_validity = 0, valid = 0;
    for (int y = 0; y < stored.rows; ++y) {
      for (int x = 0; x < stored.cols; ++x) {
        const cv::Vec2f s = stored.at<cv::Vec2f>(y, x);
        const bool known = std::abs(s[0]) <= 1e9f && std::abs(s[1]) <= 1e9f;
        const bool is_valid = sample.flow.valid.at<uint8_t>(y, x) == kValid;
        if (known != is_valid) ++mismatched_validity;
        if (!is_valid) continue;
        ++valid;
        const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
        max_stored = std::max({max_stored,
                               double(std::abs(f[0] - s[0])),
                               double(std::abs(f[1] - s[1]))});
        const cv::Vec2d e = exact.flow.at<cv::Vec2d>(y, x);
        max_exact =
            std::max({max_exact, std::abs(f[0] - e[0]), std::abs(f[1] - e[1])});
      }
    }
    EXPECT_EQ(mismatched_validity, 0) << sample.key;
    EXPECT_EQ(max_stored, 0.0) << sample.key;
    EXPECT_LE(max_exact, 1e-4) << sample.key;
    EXPECT_GT(valid, stored.rows * stored.cols / 2);
  }
}

TEST(AutoFlow, EnumerationSplitsAndOptions) {
  const fs::path root = Synth(TestDir(), 4);
  const auto all = Open(root);
  ASSERT_EQ(all->NumSamples(), 4u);
  // Parts in order, folders sorted by name within each; train before val.
  EXPECT_EQ(all->Describe(0).key, "autoflow_table_0_batch_1_0_1");
  EXPECT_EQ(all->Describe(1).key, "autoflow_table_0_batch_2_0_1");
  EXPECT_EQ(all->Describe(2).key, "autoflow_table_0_batch_4_0_1");
  EXPECT_EQ(all->Describe(3).key, "autoflow_table_0_batch_3_0_1");
  EXPECT_EQ(all->Describe(2).group, "train");
  EXPECT_EQ(all->Describe(3).group, "val");
  const auto val = Open(root, Choices().Split("val"));
  ASSERT_EQ(val->NumSamples(), 1u);
  EXPECT_EQ(val->Describe(0).key, "autoflow_table_0_batch_3_0_1");
  EXPECT_EQ(val->Convert(0).meta["split"], "val");
  EXPECT_EQ(Open(root, Choices().Split("train"))->NumSamples(), 3u);
  // One part folder as the root.
  EXPECT_EQ(Open(root / "static_40k_png_2_of_4")->NumSamples(), 2u);
  // Without the list: unsplit, and --split needs it.
  fs::remove(root / "AutoFlow_val.txt");
  EXPECT_EQ(Open(root)->Convert(0).meta["split"], "unsplit");
  ExpectFileError([&] { Open(root, Choices().Split("val")); },
                  "AutoFlow_val.txt",
                  "not found");
  testing::ExpectLimitKeepsTheFirst(AutoFlowReader(), root, 2);
  // The authors split train / val only.
  EXPECT_THROW(Open(root, Choices().Split("test")), std::invalid_argument);
  // A name in two parts is an error, not a silent overwrite.
  fs::copy(root / "static_40k_png_1_of_4" / "table_0_batch_1",
           root / "static_40k_png_2_of_4" / "table_0_batch_1",
           fs::copy_options::recursive);
  ExpectFileError([&] { Open(root); }, "table_0_batch_1", "also used by");
}

TEST(AutoFlow, BadInputNamesTheFile) {
  const fs::path dir = TestDir();
  fs::create_directories(dir / "empty");
  ExpectFileError([&] { Open(dir / "empty"); }, "empty", "static_40k_png");
  const fs::path root = Synth(dir, 2);
  const fs::path flo =
      root / "static_40k_png_1_of_4" / "table_0_batch_1" / "forward.flo";
  fs::resize_file(flo, fs::file_size(flo) - 100);
  const auto source = Open(root);
  ExpectFileError([&] { source->Convert(0); }, "forward.flo", "");
  const fs::path image =
      root / "static_40k_png_2_of_4" / "table_0_batch_2" / "im1.png";
  fs::resize_file(image, fs::file_size(image) / 2);
  ExpectFileError([&] { source->Convert(1); }, "im1.png", "");
}

TEST(AutoFlow, PipelineWritesReadableShards) {
  const fs::path root = Synth(TestDir(), 2);
  const PipelineSummary summary =
      testing::ConvertAndReadBack(*Open(root), root.parent_path() / "shards");
  EXPECT_EQ(summary.written_samples, 2u);
}

}  // namespace
}  // namespace panconvert
