#include "readers/fallingthings.h"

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

constexpr testing::ReaderOpener Open(&FallingThingsReader);

// One sequence (mixed/kitchen_0) of one frame.
fs::path SynthRoot() {
  return testing::CopyOfSynthTree(
      FallingThingsReader(), TestDir() / "fat", 5, 1);
}

// The FAT rig as the test knows it: 960x540, fx = 768.16058349609375 (the
// real _camera_settings.json value), principal point at the image centre,
// baseline 6 cm; poses from SynthTrajectory(seed, s, frames) at 0.75 of the
// demo distance (fallingthings.cc).
StereoRig SynthRig(int sequence, int frames, int frame) {
  SynthTrajectoryOptions motion;
  motion.distance_scale = 0.75;
  return {
      PinholeCamera::SquarePixels(960, 540, 768.16058349609375, 479.5, 269.5),
      SynthTrajectory(5, sequence, frames, motion)[frame],
      0.06};
}

// FAT's depth PNG decoded here: 0.1 mm per code; 0 (no hit) and 65535
// (saturated) are no measurement, 0 m.
cv::Mat DepthInMetres(const cv::Mat& raw) {
  cv::Mat depth(raw.size(), CV_64FC1);
  for (int y = 0; y < raw.rows; ++y) {
    for (int x = 0; x < raw.cols; ++x) {
      const uint16_t code = raw.at<uint16_t>(y, x);
      depth.at<double>(y, x) = code == 0 || code == 65535 ? 0.0 : code * 1e-4;
    }
  }
  return depth;
}

TEST(FallingThings, SynthConvertsToTheStoredAndTheExactGeometry) {
  const fs::path root = SynthRoot();
  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 2u);
  const StereoRig rig = SynthRig(0, 1, 0);
  const Scene scene = MakeSynthScene(5);
  for (size_t i = 0; i < 2; ++i) {
    const bool left = i == 0;
    const Sample sample = source->Convert(i);
    const PlannedSample planned = source->Describe(i);
    EXPECT_EQ(sample.key,
              left ? "fallingthings_mixed_kitchen_0_000000_l2r"
                   : "fallingthings_mixed_kitchen_0_000000_r2l");
    EXPECT_EQ(sample.meta["baseline"], 0.06);
    EXPECT_EQ(sample.meta["focal_px"], 768.16058349609375);
    EXPECT_EQ(sample.meta["K0"][0][2], 479.5);
    EXPECT_EQ(sample.image1, ReadFileBytes(root / planned.source_paths[1]));
    const RayCastCamera camera0 = left ? rig.Left() : rig.Right();
    const RayCastCamera camera1 = left ? rig.Right() : rig.Left();
    // The stored depth by an independent decode, in metres.
    const cv::Mat raw = cv::imread((root / planned.source_paths[2]).string(),
                                   cv::IMREAD_UNCHANGED);
    ASSERT_EQ(raw.type(), CV_16UC1);
    const cv::Mat depth = DepthInMetres(raw);
    // Ground truth from the stored values by the ray caster's own route
    // (unproject with the stored planar depth, project into the other view):
    // checks d = fx B / Z, the side of the baseline and the sign.
    const DepthProjectionResult stored =
        ProjectDepthMap(camera0, depth, DepthKind::kPlanarZ, camera1);
    // Exact geometry (before the 0.1 mm quantisation).
    RenderOptions geometry_only;
    geometry_only.image = false;
    const RenderResult exact = Render(scene, camera0, geometry_only);
    double max_stored = 0.0, max_exact_excess = 0.0, max_bound = 0.0;
    int valid = 0, disagree = 0, saturated = 0;
    for (int y = 0; y < raw.rows; ++y) {
      for (int x = 0; x < raw.cols; ++x) {
        const uint16_t code = raw.at<uint16_t>(y, x);
        saturated += code == 65535;
        const bool ok = sample.flow.valid.at<uint8_t>(y, x) == kValid;
        // Valid iff the stored depth is a measurement (disparities here are
        // far below the 1000 px cap).
        if (ok != (code != 0 && code != 65535)) ++disagree;
        if (!ok) continue;
        ++valid;
        const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
        const auto status =
            static_cast<CorrespondenceStatus>(stored.status.at<uint8_t>(y, x));
        if (status == CorrespondenceStatus::kValid ||
            status == CorrespondenceStatus::kOutOfView) {
          const cv::Vec2d g = stored.flow.at<cv::Vec2d>(y, x);
          max_stored = std::max(
              {max_stored, std::abs(f[0] - g[0]), std::abs(f[1] - g[1])});
        } else {
          ++disagree;
        }
        // |delta d| = f B |1/Z_stored - 1/Z| with |Z_stored - Z| <= 0.05 mm.
        const double z = exact.depth64.at<double>(y, x);
        const double zs = code * 1e-4;
        const double fb = 768.16058349609375 * 0.06;
        const double bound = fb * 0.5e-4 / (zs * (zs - 0.5e-4)) + 1e-5;
        const double exact_u = (left ? -1.0 : 1.0) * fb / z;
        max_exact_excess =
            std::max(max_exact_excess, std::abs(f[0] - exact_u) - bound);
        max_bound = std::max(max_bound, bound);
      }
    }
    EXPECT_EQ(disagree, 0);
    EXPECT_GT(valid, raw.rows * raw.cols * 8 / 10);
    EXPECT_LE(max_stored, 1e-4) << "against the stored depth";
    EXPECT_LE(max_exact_excess, 0.0)
        << "beyond the 0.1 mm quantisation bound (max bound " << max_bound
        << " px)";
    EXPECT_LT(max_bound, 1e-3);
    EXPECT_EQ(cv::countNonZero(raw == 0), 0) << "every pixel hits the scene";
    (void)saturated;  // far wall pixels may saturate; they are invalid above
  }
}

TEST(FallingThings, EnumeratesSplitsCamerasAndFrames) {
  // mixed/kitchen_0 and single/002_master_chef_can_16k/kitchen_0 with two
  // frames each: copies of one synth frame (enumeration reads no pixels).
  const fs::path root = SynthRoot();
  const fs::path mixed = root / "mixed" / "kitchen_0";
  for (const char* name :
       {".left.jpg", ".right.jpg", ".left.depth.png", ".right.depth.png"}) {
    fs::copy_file(mixed / (std::string("000000") + name),
                  mixed / (std::string("000001") + name));
  }
  fs::create_directories(root / "single" / "002_master_chef_can_16k");
  fs::copy(mixed, root / "single" / "002_master_chef_can_16k" / "kitchen_0");
  const auto all = Open(root);
  ASSERT_EQ(all->NumSamples(), 8u);
  EXPECT_EQ(all->Describe(0).key, "fallingthings_mixed_kitchen_0_000000_l2r");
  EXPECT_EQ(all->Describe(1).key, "fallingthings_mixed_kitchen_0_000000_r2l");
  EXPECT_EQ(all->Describe(2).key, "fallingthings_mixed_kitchen_0_000001_l2r");
  EXPECT_EQ(
      all->Describe(4).key,
      "fallingthings_single_002_master_chef_can_16k_kitchen_0_000000_l2r");
  EXPECT_EQ(all->Describe(4).group, "single");
  EXPECT_EQ(
      all->Describe(1).source_paths,
      (std::vector<std::string>{"mixed/kitchen_0/000000.right.jpg",
                                "mixed/kitchen_0/000000.left.jpg",
                                "mixed/kitchen_0/000000.right.depth.png",
                                "mixed/kitchen_0/_camera_settings.json"}));
  const Sample r2l = all->Convert(1);
  EXPECT_EQ(r2l.meta["reverse_key"], all->Describe(0).key);
  EXPECT_EQ(r2l.meta["reference"], "right");
  EXPECT_EQ(r2l.meta["disparity_source"], "depth");

  EXPECT_EQ(Open(root, Choices().Split("mixed"))->NumSamples(), 4u);
  EXPECT_EQ(Open(root, Choices().Split("single").Camera("right"))->NumSamples(),
            2u);
  EXPECT_EQ(Open(root, Choices().Camera("left"))->Describe(1).key,
            "fallingthings_mixed_kitchen_0_000001_l2r");
  // The parent of fat/ works too.
  EXPECT_EQ(Open(root.parent_path())->Describe(0).source_paths[0],
            "fat/mixed/kitchen_0/000000.left.jpg");
  testing::ExpectLimitKeepsTheFirst(FallingThingsReader(), root, 5);
  testing::ExpectTasksBesideEmittedRejected(FallingThingsReader(), root);
  fs::remove_all(root / "single");
  ExpectFileError([&] { Open(root, Choices().Split("single")); },
                  root.string(),
                  "for --split single");
}

// A frame is found by any of its files: without its left image both its
// samples are still enumerated and are rejects naming the missing file.
TEST(FallingThings, MissingLeftImageIsRejectNamingIt) {
  const fs::path root = SynthRoot();
  const std::string left = "mixed/kitchen_0/000000.left.jpg";
  ASSERT_EQ(Open(root)->Describe(0).source_paths[0], left);
  EXPECT_EQ(testing::ExpectRemovedFileRejectsItsReaders(
                FallingThingsReader(), root, left),
            2u);
}

TEST(FallingThings, BadInputNamesTheFile) {
  const fs::path dir = TestDir();
  ExpectFileError([&] { Open(dir); }, dir.string(), "not a Falling Things");
  fs::create_directories(dir / "mixed" / "kitchen_0");
  ExpectFileError([&] { Open(dir); }, dir.string(), "FAT layout");

  const fs::path root = SynthRoot();
  const auto source = Open(root);
  const fs::path folder = root / "mixed" / "kitchen_0";
  const fs::path depth = folder / "000000.left.depth.png";
  Bytes bytes = ReadFileBytes(depth);
  bytes.resize(bytes.size() / 2);
  WriteFileBytes(depth, bytes);
  ExpectFileError([&] { source->Convert(0); }, "000000.left.depth.png", "");
  // Camera settings: broken JSON, missing fx, wrong image size.
  const fs::path settings = folder / "_camera_settings.json";
  const Bytes good = ReadFileBytes(settings);
  WriteFileBytes(settings, AsBytes("{\"camera_settings\": [ {"));
  ExpectFileError(
      [&] { source->Convert(1); }, "_camera_settings.json", "not valid JSON");
  WriteFileBytes(settings,
                 AsBytes("{\"camera_settings\": [{\"intrinsic_settings\": "
                         "{\"fy\": 1, \"cx\": 1, \"cy\": 1}}]}"));
  ExpectFileError(
      [&] { source->Convert(1); }, "_camera_settings.json", "no number 'fx'");
  std::string text(good.begin(), good.end());
  text.replace(text.find("\"width\": 960"), 12, "\"width\": 961");
  WriteFileBytes(settings, AsBytes(text));
  ExpectFileError([&] { source->Convert(1); },
                  "_camera_settings.json",
                  "captured_image_size 961x540");
  fs::remove(settings);
  ExpectFileError([&] { source->Convert(1); }, "_camera_settings.json", "");
}

TEST(FallingThings, PipelineWritesReadableShards) {
  const fs::path root = SynthRoot();
  const PipelineSummary summary =
      testing::ConvertAndReadBack(*Open(root), root.parent_path() / "shards");
  EXPECT_EQ(summary.written_samples, 2u);
}

}  // namespace
}  // namespace panconvert
