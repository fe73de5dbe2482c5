// FlyingThings3D's posed samples (one camera, frames chosen by pair selection,
// both directions) against the ray caster's projection of the stored
// disparity and the exact geometry, and their enumeration and camera-file
// errors, on the synthetic trees of sceneflow_test_util.h.

#include "formats/file_error.h"
#include "formats/test_util.h"
#include "readers/reader_test_util.h"
#include "readers/sceneflow.h"
#include "readers/sceneflow_test_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <string>
#include <vector>

namespace panconvert {
namespace {

using testing::Contains;
using testing::Options;
using testing::SceneFlowSynth;
using testing::SynthRig;
using testing::TempDir;

namespace fs = std::filesystem;

// camera_data.txt parsed here by stream extraction (not formats/
// camera_text): per frame the L and R c2w matrices with Blender camera axes,
// converted by hand to cam_from_world in OpenCV axes (flip camera y and z:
// R_cv = R_blender diag(1, -1, -1); cam_from_world = (R_cv^T, -R_cv^T C)).
std::map<int, std::pair<Rigid3d, Rigid3d>> CameraDataIndependently(
    const fs::path& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << path;
  std::map<int, std::pair<Rigid3d, Rigid3d>> poses;
  std::string word;
  int frame = 0;
  while (in >> word >> frame) {
    EXPECT_EQ(word, "Frame");
    Rigid3d views[2];
    for (int v = 0; v < 2; ++v) {
      std::string tag;
      double m[16];
      in >> tag;
      EXPECT_EQ(tag, v == 0 ? "L" : "R");
      for (double& value : m) in >> value;
      Matrix3d r;
      r << m[0], -m[1], -m[2], m[4], -m[5], -m[6], m[8], -m[9], -m[10];
      const Vector3d centre(m[3], m[7], m[11]);
      views[v].rotation = r.transpose();
      views[v].translation = -(r.transpose() * centre);
    }
    poses[frame] = {views[0], views[1]};
  }
  return poses;
}

// Depth Z = factor * f B / d (f B = 1050) of a stored disparity map, NaN
// where d is no measurement.
cv::Mat DepthOfDisparity(const cv::Mat& disparity, double factor) {
  cv::Mat depth(disparity.size(), CV_64FC1);
  for (int y = 0; y < depth.rows; ++y) {
    for (int x = 0; x < depth.cols; ++x) {
      const double d = disparity.at<float>(y, x);
      depth.at<double>(y, x) = std::isfinite(d) && d > 0
                                   ? factor * 1050.0 / d
                                   : std::numeric_limits<double>::quiet_NaN();
    }
  }
  return depth;
}

// Posed pairs (one camera, frames chosen by pair selection, both
// directions): flow from depth = 1050 / stored disparity + camera_data.txt
// against the ray caster's projection of that depth (disparity parsed here)
// between the cameras of the stored poses, to 1e-4 px; valid only where the
// projection is in view and in front. Against the exact geometry (ray-cast
// Correspondence of the generator's rig) within the propagated float32
// bound: the stored disparity and the reader's float32 depth each round by
// at most 2^-24 relative, so the depth is within (1 +- 2^-23) of the exact
// one; the projection is monotonic in depth, so |error| <= max of
// |p(Z (1 +- 2^-23)) - p(Z)| (projected per pixel) + 1e-4 px.
TEST_F(SceneFlowSynth, PosedPairsMatchTheProjectionOfTheStoredDisparity) {
  ReaderOptions options = Options(*things_);
  options.tasks = {TaskKind::kPosed};
  options.camera = "left";
  const auto source = FlyingThings3DReader().Open(options);
  ASSERT_EQ(source->NumSamples(), 2u);
  EXPECT_EQ(testing::KeysOf(*source),
            (std::vector<std::string>{
                "flyingthings3d_train_a_0000_clean_left_posed_0006_0007",
                "flyingthings3d_train_a_0000_clean_left_posed_0007_0006"}));
  const auto poses = CameraDataIndependently(
      *things_ / "camera_data/TRAIN/A/0000/camera_data.txt");
  ASSERT_EQ(poses.size(), 2u);
  const Scene scene = MakeSynthScene(0);
  const PinholeCamera camera = SynthRig(1).camera;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const PlannedSample planned = source->Describe(i);
    EXPECT_EQ(planned.task, TaskKind::kPosed);
    EXPECT_EQ(planned.source_paths[2],
              "disparity/TRAIN/A/0000/left/" +
                  std::string(i == 0 ? "0006" : "0007") + ".pfm");
    EXPECT_EQ(planned.source_paths.back(),
              "camera_data/TRAIN/A/0000/camera_data.txt");
    const Sample sample = source->Convert(i);
    EXPECT_EQ(sample.meta["reverse_key"], testing::KeysOf(*source)[1 - i]);
    EXPECT_EQ(sample.meta["pose_convention_confirmed"], false);
    EXPECT_EQ(sample.meta["K0"][0][2], 479.5);
    const int f0 = i == 0 ? 6 : 7;
    const int f1 = i == 0 ? 7 : 6;
    const cv::Mat disparity =
        testing::ParsePfmIndependently(*things_ / planned.source_paths[2]);
    ASSERT_FALSE(disparity.empty()) << planned.source_paths[2];
    auto depth_scaled = [&](double factor) {
      return DepthOfDisparity(disparity, factor);
    };
    const RayCastCamera camera0(camera, poses.at(f0).first);
    const RayCastCamera camera1(camera, poses.at(f1).first);
    const double relative = std::ldexp(1.0, -23);
    const DepthProjectionResult stored = ProjectDepthMap(
        camera0, depth_scaled(1.0), DepthKind::kPlanarZ, camera1);
    const DepthProjectionResult nearer = ProjectDepthMap(
        camera0, depth_scaled(1.0 - relative), DepthKind::kPlanarZ, camera1);
    const DepthProjectionResult farther = ProjectDepthMap(
        camera0, depth_scaled(1.0 + relative), DepthKind::kPlanarZ, camera1);
    const CorrespondenceResult exact =
        Correspondence(scene, SynthRig(f0 - 5).Left(), SynthRig(f1 - 5).Left());
    const testing::QuantisedDepthFlowErrors agreement =
        testing::CompareWithQuantisedDepthProjection(
            sample.flow, stored, nearer, farther, exact);
    EXPECT_EQ(agreement.valid_off_stored, 0) << planned.key;
    EXPECT_GT(agreement.valid, kSceneFlowWidth * kSceneFlowHeight / 3)
        << planned.key;
    EXPECT_GT(agreement.compared, agreement.valid / 2) << planned.key;
    EXPECT_LE(agreement.max_stored, 1e-4) << planned.key;
    EXPECT_LE(agreement.max_excess, 0.0) << planned.key;
    std::printf(
        "%s: covisibility %.3f, max |error| %.3g px vs stored, %.3g "
        "px vs exact\n",
        planned.key.c_str(),
        sample.meta["covisibility"].get<double>(),
        agreement.max_stored,
        agreement.max_exact);
  }
}

// Posed enumeration: every task by default, cameras, Monkaa's
// camera_data/<scene>/camera_data.txt, frames missing from the camera file,
// and a bad camera file as a FileError naming it.
TEST_F(SceneFlowSynth, PosedEnumerationAndBadCameraData) {
  ReaderOptions every;
  every.root = *things_;
  const auto all = FlyingThings3DReader().Open(every);
  EXPECT_EQ(all->NumSamples(), 8u + 4u);
  EXPECT_EQ(all->ByteOptions()["tasks"], "flow,stereo,posed");
  const std::vector<std::string> keys = testing::KeysOf(*all);
  EXPECT_TRUE(Contains(
      keys, "flyingthings3d_train_a_0000_clean_right_posed_0007_0006"));
  every.root = *monkaa_;
  every.tasks = {TaskKind::kPosed};
  const auto monkaa = MonkaaReader().Open(every);
  EXPECT_EQ(testing::KeysOf(*monkaa),
            (std::vector<std::string>{
                "monkaa_synth_scene_0_x2_clean_left_posed_0000_0001",
                "monkaa_synth_scene_0_x2_clean_left_posed_0001_0000",
                "monkaa_synth_scene_0_x2_clean_right_posed_0000_0001",
                "monkaa_synth_scene_0_x2_clean_right_posed_0001_0000"}));
  EXPECT_EQ(monkaa->Describe(0).source_paths.back(),
            "camera_data/synth_scene_0_x2/camera_data.txt");

  const fs::path root = TempDir("posed_camera_data");
  fs::copy(*things_, root, fs::copy_options::recursive);
  const fs::path camera_file =
      root / "camera_data/TRAIN/A/0000/camera_data.txt";
  std::string text;
  {
    std::ifstream in(camera_file);
    text.assign(std::istreambuf_iterator<char>(in), {});
  }
  ReaderOptions options = Options(root);
  options.tasks = {TaskKind::kPosed};
  // Frame 7 missing from the camera file: no pair is left.
  std::ofstream(camera_file, std::ios::trunc)
      << text.substr(0, text.find("Frame 7")) << std::flush;
  testing::ExpectFileError([&] { FlyingThings3DReader().Open(options); },
                           root.string(),
                           "holds no flyingthings3d sample");
  // A truncated R row.
  std::string bad = text;
  const size_t r_row = bad.find("\nR ") + 1;
  bad.erase(bad.rfind(' ', bad.find('\n', r_row)),
            bad.find('\n', r_row) - bad.rfind(' ', bad.find('\n', r_row)));
  std::ofstream(camera_file, std::ios::trunc) << bad << std::flush;
  testing::ExpectPlanningReject(
      [&] { return FlyingThings3DReader().Open(options); },
      "camera_data.txt",
      "line 3: expected 'R' and 16 numbers for frame 6");
  // Flow and stereo do not read it.
  options.tasks = {TaskKind::kFlow, TaskKind::kStereo};
  EXPECT_EQ(FlyingThings3DReader().Open(options)->NumSamples(), 8u);
  fs::remove_all(root);
}

}  // namespace
}  // namespace panconvert
