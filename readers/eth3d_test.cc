#include "readers/eth3d.h"

#include "evaluate/validation.h"
#include "formats/image.h"
#include "formats/shard_reader.h"
#include "formats/test_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::ExpectFileError;
using testing::TestDir;

std::unique_ptr<SampleSource> Open(const fs::path& root) {
  ReaderOptions options;
  options.root = root;
  return Eth3dReader().Open(options);
}

// An independent PFM parse ("Pf", negative scale, rows bottom-to-top).
cv::Mat ParsePfm(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string magic;
  int w = 0, h = 0;
  double scale = 0.0;
  in >> magic >> w >> h >> scale;
  in.get();
  if (magic != "Pf" || scale >= 0.0 || w <= 0 || h <= 0) return {};
  cv::Mat data(h, w, CV_32FC1);
  for (int y = h - 1; y >= 0; --y) {
    in.read(reinterpret_cast<char*>(data.ptr<float>(y)), 4ll * w);
  }
  if (!in) return {};
  return data;
}

// Synth (2 scenes): flow = -d of the stored PFM parsed here, bit for bit,
// valid iff finite; exact geometry within float32 rounding (<= 1e-4 px);
// grey images kept as shipped; shards validate by warping.
TEST(Eth3d, SynthConvertsToTheStoredAndTheExactDisparity) {
  const fs::path root = TestDir() / "eth3d";
  SynthOptions synth;
  synth.out = root;
  synth.seed = 6;
  synth.frames = 2;
  Eth3dReader().Synth(synth);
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
    EXPECT_FALSE(sample.meta.contains("reverse_key"));
    EXPECT_EQ(sample.image0, ReadFileBytes(root / planned.source_paths[0]));
    EXPECT_EQ(cv::imread((root / planned.source_paths[0]).string(),
                         cv::IMREAD_UNCHANGED)
                  .channels(),
              1);
    StereoRig rig;
    rig.camera.width = 752;
    rig.camera.height = 480;
    rig.camera.fx = rig.camera.fy = 540.0;
    rig.camera.cx = 375.5;
    rig.camera.cy = 239.5;
    rig.baseline = 0.06;
    rig.left_from_world = SynthTrajectory(6, static_cast<int>(i), 1)[0];
    const StereoResult exact =
        StereoDisparity(scene, rig, StereoReference::kLeft);
    const cv::Mat stored = ParsePfm(root / planned.source_paths[2]);
    ASSERT_EQ(stored.size(), sample.flow.flow.size());
    int mismatches = 0, valid = 0;
    double max_exact = 0.0;
    for (int y = 0; y < stored.rows; ++y) {
      for (int x = 0; x < stored.cols; ++x) {
        const float d = stored.at<float>(y, x);
        const bool ok = sample.flow.valid.at<uint8_t>(y, x) == kValid;
        const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
        if (ok != std::isfinite(d)) ++mismatches;
        if (!ok) continue;
        ++valid;
        if (f[0] != -d || f[1] != 0.0f) ++mismatches;
        max_exact = std::max(
            max_exact,
            std::abs(f[0] - exact.correspondence.flow.at<cv::Vec2d>(y, x)[0]));
      }
    }
    EXPECT_EQ(mismatches, 0);
    EXPECT_GT(valid, stored.rows * stored.cols * 9 / 10);
    EXPECT_LE(max_exact, 1e-4);
    EXPECT_EQ(sample.meta["nonoccluded_pixels"], cv::countNonZero(exact.valid));
  }

  PipelineOptions pipeline;
  pipeline.out_dir = root.parent_path() / "shards";
  pipeline.threads = 2;
  const PipelineSummary summary = RunShardPipeline(*source, pipeline);
  std::printf("pipeline: %llu samples in %.2f s\n",
              static_cast<unsigned long long>(summary.written_samples),
              summary.seconds);
  EXPECT_EQ(summary.written_samples, 2u);
  const auto shard = OpenShard(pipeline.out_dir / "shard-000000.tar");
  EXPECT_EQ(shard->GetSample("eth3d_synth_1_l2r").meta["scene"], "synth_1");
  ValidationOptions validation;
  validation.threads = 2;
  const ValidationReport report = ValidateShards(pipeline.out_dir, validation);
  std::printf("%s", report.Text().c_str());
  ASSERT_EQ(report.datasets.size(), 1u);
  EXPECT_EQ(report.datasets[0].failed, 0u);
  EXPECT_FALSE(report.any_failed());

  // Options and bad input.
  ReaderOptions options;
  options.root = root;
  options.limit = 1;
  EXPECT_EQ(Eth3dReader().Open(options)->NumSamples(), 1u);
  options.limit = 0;
  options.camera = "right";
  EXPECT_THROW(Eth3dReader().Open(options), std::invalid_argument);
  options.camera = "";
  options.pass = "Q";
  EXPECT_THROW(Eth3dReader().Open(options), std::invalid_argument);
  options.pass = "";
  options.tasks = {TaskKind::kFlow};
  EXPECT_THROW(Eth3dReader().Open(options), std::invalid_argument);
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
  ExpectFileError([&] { Open(root / "missing"); }, "missing", "");
  ExpectFileError([&] { Open(root / "two_view_training"); },
                  "two_view_training",
                  "no two_view_training/");
}

}  // namespace
}  // namespace panconvert
