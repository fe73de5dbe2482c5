#include "readers/middlebury2014.h"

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
#include <cstring>
#include <fstream>
#include <sstream>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::ExpectFileError;
using testing::TestDir;

std::unique_ptr<SampleSource> Open(const fs::path& root,
                                   const std::string& pass = "",
                                   const std::string& camera = "") {
  ReaderOptions options;
  options.root = root;
  options.pass = pass;
  options.camera = camera;
  return Middlebury2014Reader().Open(options);
}

// An independent PFM parse ("Pf", W H, negative scale = little-endian, rows
// bottom-to-top), returned top row first.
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

// Synth: 1 scene, both views. (a) converted flow = -d (l2r) / +d (r2l) of
// the stored PFM parsed here, bit for bit, valid iff finite; (b) against
// the exact ray-cast disparity: float32 rounding only (<= 1e-4 px); the
// occluded count equals mask value 128 pixels.
TEST(Middlebury2014, SynthConvertsToTheStoredAndTheExactDisparity) {
  const fs::path root = TestDir() / "MiddEval3";
  SynthOptions synth;
  synth.out = root;
  synth.seed = 4;
  synth.frames = 1;
  Middlebury2014Reader().Synth(synth);
  const auto source = Open(root);
  ASSERT_EQ(source->NumSamples(), 2u);
  StereoRig rig;
  rig.camera.width = 741;
  rig.camera.height = 497;
  rig.camera.fx = rig.camera.fy = 999.421;
  rig.camera.cx = 294.182;
  rig.camera.cy = 252.932;
  rig.baseline = 0.193001;
  rig.left_from_world = SynthTrajectory(4, 0, 1)[0];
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
    const cv::Mat stored = ParsePfm(root / planned.source_paths[2]);
    ASSERT_EQ(stored.size(), sample.flow.flow.size());
    const StereoResult exact = StereoDisparity(
        scene, rig, left ? StereoReference::kLeft : StereoReference::kRight);
    const cv::Mat mask = cv::imread((root / planned.source_paths[4]).string(),
                                    cv::IMREAD_UNCHANGED);
    int mismatches = 0, valid = 0;
    double max_exact = 0.0;
    for (int y = 0; y < stored.rows; ++y) {
      for (int x = 0; x < stored.cols; ++x) {
        const float d = stored.at<float>(y, x);
        const bool ok = sample.flow.valid.at<uint8_t>(y, x) == kValid;
        const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
        if (ok != std::isfinite(d)) ++mismatches;
        if (ok != (mask.at<uint8_t>(y, x) != 0)) ++mismatches;
        if (!ok) continue;
        ++valid;
        if (f[0] != (left ? -d : d) || f[1] != 0.0f) ++mismatches;
        max_exact = std::max(
            max_exact,
            std::abs(f[0] - exact.correspondence.flow.at<cv::Vec2d>(y, x)[0]));
      }
    }
    EXPECT_EQ(mismatches, 0);
    EXPECT_GT(valid, stored.rows * stored.cols * 9 / 10);
    EXPECT_LE(max_exact, 1e-4) << "float32 of the exact disparity";
    EXPECT_EQ(sample.meta["occluded_pixels"], cv::countNonZero(mask == 128));
    EXPECT_GT(sample.meta["occluded_pixels"].get<int>(), 0);
  }
  // Enumeration options.
  EXPECT_EQ(Open(root, "", "right")->NumSamples(), 1u);
  EXPECT_EQ(Open(root, "", "right")->Describe(0).key,
            "middlebury2014_q_synth0_r2l");
  EXPECT_THROW(Open(root, "X"), std::invalid_argument);
  EXPECT_THROW(Open(root, "", "middle"), std::invalid_argument);
  ExpectFileError([&] { Open(root, "H"); }, root.string(), "no trainingH/");
  ReaderOptions options;
  options.root = root;
  options.tasks = {TaskKind::kFlow};
  EXPECT_THROW(Middlebury2014Reader().Open(options), std::invalid_argument);
  options.tasks = {TaskKind::kStereo};
  options.limit = 1;
  EXPECT_EQ(Middlebury2014Reader().Open(options)->NumSamples(), 1u);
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
  ExpectFileError([&] { Open(root / "missing"); }, "missing", "");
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
  const cv::Mat stored = ParsePfm(scene / "disp0GT.pfm");
  const cv::Mat mask =
      cv::imread((scene / "mask0nocc.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(stored.size(), cv::Size(741, 497));
  int mismatches = 0, unknown = 0, mask_disagree = 0;
  for (int y = 0; y < stored.rows; ++y) {
    for (int x = 0; x < stored.cols; ++x) {
      const float d = stored.at<float>(y, x);
      const bool ok = sample.flow.valid.at<uint8_t>(y, x) == kValid;
      const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
      if (ok != std::isfinite(d)) ++mismatches;
      if (ok && (f[0] != -d || f[1] != 0.0f)) ++mismatches;
      if (!std::isfinite(d)) ++unknown;
      if ((mask.at<uint8_t>(y, x) == 0) != !std::isfinite(d)) ++mask_disagree;
    }
  }
  EXPECT_EQ(mismatches, 0);
  EXPECT_EQ(unknown, 7684);
  EXPECT_EQ(mask_disagree, 0);
  EXPECT_EQ(sample.meta["occluded_pixels"], 41515);
  EXPECT_DOUBLE_EQ(sample.meta["doffs"].get<double>(), 32.778);
  EXPECT_DOUBLE_EQ(sample.meta["baseline"].get<double>(), 0.193001);
  EXPECT_EQ(sample.meta["K1"][0][2], 326.96);

  PipelineOptions pipeline;
  pipeline.out_dir = root.parent_path() / "shards";
  pipeline.threads = 2;
  const PipelineSummary summary = RunShardPipeline(*source, pipeline);
  EXPECT_EQ(summary.written_samples, 1u);
  const auto shard = OpenShard(pipeline.out_dir / "shard-000000.tar");
  EXPECT_EQ(shard->GetSample(sample.key).image0, sample.image0);
  ValidationOptions validation;
  validation.threads = 2;
  const ValidationReport report = ValidateShards(pipeline.out_dir, validation);
  std::printf("%s", report.Text().c_str());
  ASSERT_EQ(report.datasets.size(), 1u);
  EXPECT_EQ(report.datasets[0].failed, 0u);
  EXPECT_EQ(report.datasets[0].passed, 1u);
}

}  // namespace
}  // namespace panconvert
