// Files a posed reader reads while planning (depth for pair selection, pose,
// calibration and annotation files), damaged in the reader's own synthetic
// layout: the run goes on, the dropped view or sequence becomes planned
// rejects naming the file, converted + rejected = enumerated holds and
// --on-error fail stops with a FileError naming the file.

#include "formats/file_error.h"
#include "formats/test_util.h"
#include "pipeline/shard_pipeline.h"
#include "readers/reader.h"
#include "readers/reader_test_util.h"
#include "readers/registry.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

struct DamageCase {
  std::string dataset;
  // The damaged file, relative to the synthetic root.
  std::string file;
  uint64_t keep_bytes;  // truncated to this size
  // What the rejects stand for: "dropped frame" (one view of a pair
  // selection) or "every posed pair" (a whole sequence).
  std::string consequence;
};

std::string Name(const ::testing::TestParamInfo<DamageCase>& info) {
  std::string name =
      info.param.dataset + "_" +
      (info.param.consequence == "dropped frame" ? "view" : "sequence");
  return name;
}

// One synthetic tree per dataset for the whole binary; each test damages a
// copy.
const fs::path& SynthTree(const std::string& dataset) {
  return testing::CachedSynthTree(dataset, [&](const fs::path& dir) {
    SynthOptions synth;
    synth.out = dir;
    synth.seed = 5;
    synth.sequences = 1;
    synth.frames = 4;
    GetReader(dataset).Synth(synth);
  });
}

class PlanningRejects : public ::testing::TestWithParam<DamageCase> {
 protected:
  void TearDown() override { fs::remove_all(work_); }

  // A copy of the synthetic tree with the case's file truncated.
  fs::path DamagedRoot() {
    const DamageCase& c = GetParam();
    work_ = testing::TestDir();
    const fs::path root = work_ / "root";
    fs::copy(SynthTree(c.dataset), root, fs::copy_options::recursive);
    EXPECT_TRUE(fs::is_regular_file(root / c.file)) << c.file;
    fs::resize_file(root / c.file, c.keep_bytes);
    return root;
  }

  std::unique_ptr<SampleSource> Open(const fs::path& root) {
    ReaderOptions options;
    options.root = root;
    options.tasks = {TaskKind::kPosed};
    return GetReader(GetParam().dataset).Open(options);
  }

  fs::path work_;
};

TEST_P(PlanningRejects, DamagedPlanningFileBecomesRejectsNamingIt) {
  const DamageCase& c = GetParam();
  const fs::path clean_root = SynthTree(c.dataset);
  const size_t clean = Open(clean_root)->NumSamples();
  ASSERT_GT(clean, 0u);

  const fs::path root = DamagedRoot();
  std::unique_ptr<SampleSource> source;
  ASSERT_NO_THROW(source = Open(root));
  size_t planned_rejects = 0;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const PlannedSample planned = source->Describe(i);
    if (!planned.planning_error) {
      // No selected pair uses the dropped view.
      for (const std::string& path : planned.source_paths) {
        EXPECT_NE(path, c.file) << planned.key;
      }
      continue;
    }
    ++planned_rejects;
    EXPECT_TRUE(planned.key.ends_with("unreadable")) << planned.key;
    EXPECT_EQ(planned.task, TaskKind::kPosed);
    EXPECT_EQ(planned.source_paths, std::vector<std::string>{c.file});
    try {
      source->Convert(i);
      ADD_FAILURE() << planned.key << " converted";
    } catch (const FileError& e) {
      EXPECT_EQ(e.path(), root / c.file);
      EXPECT_NE(std::string(e.what()).find(c.consequence), std::string::npos)
          << e.what();
      if (c.consequence == "dropped frame") {
        EXPECT_NE(std::string(e.what()).find("candidate partners: "),
                  std::string::npos)
            << e.what();
      }
    }
  }
  EXPECT_GE(planned_rejects, 1u);
  EXPECT_LT(source->NumSamples(), clean + planned_rejects);

  // Through the pipeline: converted + rejected = enumerated, the rejects
  // name the file; --on-error fail stops naming it.
  PipelineOptions pipeline;
  pipeline.out_dir = work_ / "out";
  pipeline.prefix = c.dataset;
  pipeline.threads = 2;
  const PipelineSummary summary = RunShardPipeline(*source, pipeline);
  EXPECT_EQ(summary.written_samples + summary.rejected_samples,
            source->NumSamples());
  EXPECT_GE(summary.rejected_samples, planned_rejects);
  std::ifstream index_file(pipeline.out_dir / "index.json");
  const nlohmann::json index = nlohmann::json::parse(index_file);
  EXPECT_EQ(index.at("num_samples").get<uint64_t>() +
                index.at("num_rejects").get<uint64_t>(),
            index.at("num_planned").get<uint64_t>());
  std::ifstream rejects(pipeline.out_dir / "rejects.jsonl");
  std::string line;
  size_t naming = 0;
  while (std::getline(rejects, line)) {
    naming += line.find(c.file) != std::string::npos ? 1 : 0;
  }
  EXPECT_GE(naming, planned_rejects);

  pipeline.out_dir = work_ / "out_fail";
  pipeline.on_error = OnError::kFail;
  try {
    RunShardPipeline(*source, pipeline);
    ADD_FAILURE() << "--on-error fail converted a damaged tree";
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find(c.file), std::string::npos)
        << e.what();
  }
}

INSTANTIATE_TEST_SUITE_P(
    PosedReaders,
    PlanningRejects,
    ::testing::Values(
        DamageCase{"hypersim",
                   "ai_001_001/images/scene_cam_00_geometry_hdf5/"
                   "frame.0001.depth_meters.hdf5",
                   3000,
                   "dropped frame"},
        DamageCase{"hypersim",
                   "ai_001_001/_detail/cam_00/camera_keyframe_positions.hdf5",
                   100,
                   "every posed pair"},
        DamageCase{"tartanair",
                   "raycastdemo/Easy/P000/depth_left/000001_left_depth.npy",
                   40,
                   "dropped frame"},
        DamageCase{"tartanair",
                   "raycastdemo/Easy/P000/pose_left.txt",
                   40,
                   "every posed pair"},
        DamageCase{
            "kubric", "video_0000/depth_00001.tiff", 40, "dropped frame"},
        DamageCase{
            "kubric", "video_0000/metadata.json", 40, "every posed pair"},
        DamageCase{"vkitti2",
                   "vkitti_2.0.3_depth/Scene01/clone/frames/depth/Camera_0/"
                   "depth_00001.png",
                   40,
                   "dropped frame"},
        DamageCase{"vkitti2",
                   "vkitti_2.0.3_textgt/Scene01/clone/extrinsic.txt",
                   40,
                   "every posed pair"},
        DamageCase{"dynamic_replica",
                   "valid/raycast000-3_obj_source_left/depths/"
                   "raycast000-3_obj_source_left_0001.geometric.png",
                   40,
                   "dropped frame"},
        DamageCase{"dynamic_replica",
                   "valid/frame_annotations_valid.jgz",
                   40,
                   "every posed sample"},
        DamageCase{"flyingthings3d",
                   "disparity/TRAIN/A/0000/left/0007.pfm",
                   40,
                   "dropped frame"},
        DamageCase{"flyingthings3d",
                   "camera_data/TRAIN/A/0000/camera_data.txt",
                   40,
                   "every posed pair"},
        DamageCase{"megadepth",
                   "Undistorted_SfM/0000/sparse/images.bin",
                   40,
                   "every posed pair"}),
    Name);

}  // namespace
}  // namespace panconvert
