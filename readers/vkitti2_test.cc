#include "readers/vkitti2.h"

#include "formats/camera_text.h"
#include "formats/image.h"
#include "formats/test_util.h"
#include "readers/reader_test_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"
#include "synth/vkitti2.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <regex>
#include <set>
#include <sstream>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::ExpectFileError;

constexpr uint64_t kSeed = 5;
constexpr double kBaseline = 0.532725;
constexpr double kFocal = 725.0087;

// The generator's camera (vkitti2.cc): 1242x375, intrinsic.txt values.
PinholeCamera Vkitti2Camera() {
  PinholeCamera camera;
  camera.width = 1242;
  camera.height = 375;
  camera.fx = camera.fy = kFocal;
  camera.cx = 620.5;
  camera.cy = 187.0;
  return camera;
}

// The generator's rig at `frame` (Camera_0 left, Camera_1 right).
StereoRig ExactRig(int frame) {
  StereoRig rig;
  rig.camera = Vkitti2Camera();
  rig.left_from_world =
      SynthTrajectory(kSeed, 0, 3, Vkitti2SynthMotion())[frame];
  rig.baseline = kBaseline;
  return rig;
}

RayCastCamera ExactCamera(int camera, int frame) {
  const StereoRig rig = ExactRig(frame);
  return camera == 0 ? rig.Left() : rig.Right();
}

// One synthetic dataset per test binary (per-tarball layout, Scene01/clone,
// 3 frames); tests get a copy.
fs::path SynthRoot() {
  return testing::CopyOfSynthTree(Vkitti2Reader(),
                                  testing::TestDir() / Vkitti2Reader().name(),
                                  kSeed,
                                  /*frames=*/3,
                                  /*sequences=*/1);
}

std::unique_ptr<SampleSource> Open(const fs::path& root,
                                   std::set<TaskKind> tasks = {},
                                   const std::string& split = "",
                                   const std::string& pass = "",
                                   const std::string& camera = "",
                                   uint64_t limit = 0) {
  // No tasks = flow and stereo: the posed samples need pair selection,
  // which costs time, so the tests that want them ask for them.
  if (tasks.empty()) tasks = {TaskKind::kFlow, TaskKind::kStereo};
  return testing::OpenReader(Vkitti2Reader(),
                             root,
                             testing::Choices{}
                                 .Tasks(std::move(tasks))
                                 .Split(split)
                                 .Pass(pass)
                                 .Camera(camera)
                                 .Limit(limit));
}

std::string Frame(int f) {
  char buffer[16];
  std::snprintf(buffer, sizeof(buffer), "%05d", f);
  return buffer;
}

const fs::path kSequence = fs::path("Scene01") / "clone";

fs::path FramesDir(const fs::path& root, const std::string& kind) {
  return root / ("vkitti_2.0.3_" + kind) / kSequence / "frames" / kind;
}

using Vkitti2 = testing::TestRemovingItsDir;

// Stored depth decoded independently of the reader (OpenCV imread): metres,
// NaN for the sky code and 0; `offset` metres added to every valid pixel.
cv::Mat StoredDepth(const fs::path& png, double offset = 0.0) {
  const cv::Mat raw = cv::imread(png.string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(raw.type(), CV_16UC1) << png;
  cv::Mat depth(raw.size(), CV_64FC1);
  for (int y = 0; y < raw.rows; ++y) {
    for (int x = 0; x < raw.cols; ++x) {
      const uint16_t r = raw.at<uint16_t>(y, x);
      depth.at<double>(y, x) = r == 65535 || r == 0
                                   ? std::numeric_limits<double>::quiet_NaN()
                                   : r * 0.01 + offset;
    }
  }
  return depth;
}

// The flow of sample `key` against an independent decode of its stored PNG
// `png` and against the exact correspondence (the bounds are the test's
// below).
void ExpectFlowIsTheStoredPngAndTheExactFlow(
    const FlowField& flow,
    const std::string& key,
    const fs::path& png,
    const CorrespondenceResult& exact) {
  const cv::Mat bgr = cv::imread(png.string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(bgr.type(), CV_16UC3) << png;
  const int w = bgr.cols, h = bgr.rows;
  double max_stored = 0.0, max_excess = 0.0, max_exact = 0.0;
  int disagree_stored = 0, disagree_exact = 0, valid = 0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const cv::Vec3w raw = bgr.at<cv::Vec3w>(y, x);
      const bool ours = flow.valid.at<uint8_t>(y, x) == kValid;
      const auto status =
          static_cast<CorrespondenceStatus>(exact.status.at<uint8_t>(y, x));
      const bool defined = status != CorrespondenceStatus::kNoDepth &&
                           status != CorrespondenceStatus::kBehindTarget;
      if (ours != (raw[0] != 0)) ++disagree_stored;
      if (ours != defined) ++disagree_exact;
      if (!ours) continue;
      ++valid;
      const cv::Vec2f got = flow.flow.at<cv::Vec2f>(y, x);
      const double u = (2.0 / 65535.0 * raw[2] - 1.0) * (w - 1);
      const double v = (2.0 / 65535.0 * raw[1] - 1.0) * (h - 1);
      max_stored =
          std::max({max_stored, std::abs(got[0] - u), std::abs(got[1] - v)});
      if (!defined) continue;
      const cv::Vec2d e = exact.flow.at<cv::Vec2d>(y, x);
      max_exact = std::max(
          {max_exact, std::abs(got[0] - e[0]), std::abs(got[1] - e[1])});
      max_excess =
          std::max({max_excess,
                    std::abs(got[0] - e[0]) - ((w - 1) / 65535.0 + 1e-5),
                    std::abs(got[1] - e[1]) - ((h - 1) / 65535.0 + 1e-5)});
    }
  }
  EXPECT_EQ(disagree_stored, 0) << key;
  EXPECT_EQ(disagree_exact, 0) << key;
  EXPECT_GT(valid, w * h / 2) << key;
  EXPECT_LE(max_stored, 1e-4) << key;
  EXPECT_LE(max_excess, 0.0) << key;
  std::printf("%s: max |error| %.3g px vs stored, %.3g px vs exact\n",
              key.c_str(),
              max_stored,
              max_exact);
}

// Flow: against an independent decode of the stored PNG (OpenCV BGR, u from
// R, v from G, B = 0 invalid) to 1e-4 px with identical validity; against
// the exact correspondence within the 16-bit quantisation, half a step:
// (W - 1) / 65535 = 0.019 px for u, (H - 1) / 65535 = 0.0057 px for v, plus
// 1e-5 px of float32 rounding. Valid exactly where the surface point lies in
// front of camera 1 (the generator stores dense flow, as Virtual KITTI 2).
// Stereo: -u (l2r) / +u (r2l) against ProjectDepthMap of the stored
// centimetre depth into the other camera (1e-4 px), valid where that
// projection is in front; against StereoDisparity within the propagated
// centimetre bound f B 0.005 / (z (z - 0.005)) + 1e-5 px.
TEST_F(Vkitti2, SynthConvertsToTheStoredAndTheExactGeometry) {
  const fs::path root = SynthRoot();
  const auto source = Open(root);
  // 2 cameras x (2 forward + 2 backward) + 3 frames x 2 directions.
  ASSERT_EQ(source->NumSamples(), 14u);
  const Scene scene = MakeSynthScene(kSeed);
  for (int camera = 0; camera < 2; ++camera) {
    for (int f = 0; f < 3; ++f) {
      for (const int target : {f + 1, f - 1}) {
        if (target < 0 || target > 2) continue;
        const bool forward = target > f;
        const std::string key = "vkitti2_scene01_clone_camera_" +
                                std::to_string(camera) + "_" + Frame(f) + "_" +
                                Frame(target);
        const Sample sample =
            source->Convert(testing::SampleIndexOf(*source, key));
        EXPECT_EQ(sample.meta["reverse_key"],
                  "vkitti2_scene01_clone_camera_" + std::to_string(camera) +
                      "_" + Frame(target) + "_" + Frame(f));
        EXPECT_EQ(sample.meta["direction"], forward ? "forward" : "backward");
        EXPECT_EQ(sample.meta["pass"], "clone");
        EXPECT_EQ(sample.meta["split"], "Scene01");
        EXPECT_EQ(sample.image0_ext, "jpg");
        const fs::path png = forward
                                 ? FramesDir(root, "forwardFlow") /
                                       ("Camera_" + std::to_string(camera)) /
                                       ("flow_" + Frame(f) + ".png")
                                 : FramesDir(root, "backwardFlow") /
                                       ("Camera_" + std::to_string(camera)) /
                                       ("backwardFlow_" + Frame(f) + ".png");
        ExpectFlowIsTheStoredPngAndTheExactFlow(
            sample.flow,
            key,
            png,
            Correspondence(
                scene, ExactCamera(camera, f), ExactCamera(camera, target)));
      }
    }
  }

  for (int f = 0; f < 3; ++f) {
    for (const int camera : {0, 1}) {
      const std::string key =
          "vkitti2_scene01_clone_" + Frame(f) + (camera == 0 ? "_l2r" : "_r2l");
      const Sample sample =
          source->Convert(testing::SampleIndexOf(*source, key));
      EXPECT_EQ(sample.meta["baseline"], kBaseline);
      EXPECT_EQ(sample.meta["focal_px"], kFocal);
      EXPECT_EQ(sample.meta["reference"], camera == 0 ? "left" : "right");
      EXPECT_EQ(sample.meta["K0"][0][2], 620.5);
      const fs::path png = FramesDir(root, "depth") /
                           ("Camera_" + std::to_string(camera)) /
                           ("depth_" + Frame(f) + ".png");
      const RayCastCamera ref = ExactCamera(camera, f);
      const RayCastCamera other = ExactCamera(1 - camera, f);
      // Centimetre depth: f B 0.005 / (z (z - 0.005)) + 1e-5 px.
      const double fb = kFocal * kBaseline;
      testing::ExpectStereoIsTheStoredDepthProjection(
          sample.flow,
          key,
          StoredDepth(png),
          ref,
          other,
          scene,
          ExactRig(f),
          camera == 0 ? StereoReference::kLeft : StereoReference::kRight,
          [fb](double d) {
            const double z = fb / d;
            return fb * 0.005 / (z * (z - 0.005)) + 1e-5;
          });
    }
  }
}

// Posed pairs (per camera, frames chosen by pair selection, both
// directions): the flow from the stored centimetre depth + extrinsic.txt +
// intrinsic.txt against the ray caster's projection of the same stored depth
// (decoded here) between the cameras of the extrinsics as stored (w2c,
// OpenCV axes, read back by formats/camera_text), to 1e-4 px; valid only
// where that projection is in view and in front. Against the exact geometry
// (ray-cast Correspondence) where both are valid, within the propagated
// quantisation bound: the exact depth lies within 0.005 m of the stored one
// and the projection is monotonic in depth along the epipolar line, so
// |error| <= max over z +- 0.005 m of |p(z +- 0.005) - p(z)| (computed per
// pixel by projecting the shifted maps) + 1e-4 px of float32 rendering.
TEST_F(Vkitti2, PosedPairsMatchTheProjectionOfTheStoredDepth) {
  const fs::path root = SynthRoot();
  // Camera_0 only (Camera_1 is the same code on other files; the
  // enumeration test covers its keys): the projections dominate the time.
  const auto source = Open(root, {TaskKind::kPosed}, "", "", "Camera_0");
  ASSERT_GE(source->NumSamples(), 4u);
  const fs::path textgt = root / "vkitti_2.0.3_textgt" / kSequence;
  std::map<std::pair<int, int>, Rigid3d> stored_poses;
  for (const Vkitti2Extrinsics& row :
       ReadVkitti2Extrinsics(textgt / "extrinsic.txt")) {
    stored_poses[{row.frame, row.camera}] =
        Rigid3d::FromMatrix(row.matrix);  // w2c, OpenCV axes, as stored
  }
  const Scene scene = MakeSynthScene(kSeed);
  const std::regex pattern(
      "vkitti2_scene01_clone_camera_([01])_posed_([0-9]{5})_([0-9]{5})");
  int64_t compared = 0;
  double worst_exact = 0.0;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const PlannedSample planned = source->Describe(i);
    std::smatch match;
    ASSERT_TRUE(std::regex_match(planned.key, match, pattern)) << planned.key;
    EXPECT_EQ(planned.task, TaskKind::kPosed);
    const int camera = std::stoi(match[1]);
    const int f0 = std::stoi(match[2]);
    const int f1 = std::stoi(match[3]);
    const Sample sample = source->Convert(i);
    EXPECT_EQ(sample.meta["reverse_key"],
              "vkitti2_scene01_clone_camera_" + std::to_string(camera) +
                  "_posed_" + Frame(f1) + "_" + Frame(f0));
    EXPECT_EQ(sample.meta["depth_unit"], "cm");
    EXPECT_EQ(sample.meta["K0"][0][0], kFocal);
    ASSERT_TRUE(sample.meta.contains("T_10"));
    const fs::path depth_dir =
        FramesDir(root, "depth") / ("Camera_" + std::to_string(camera));
    const fs::path png0 = depth_dir / ("depth_" + Frame(f0) + ".png");
    const RayCastCamera camera0(Vkitti2Camera(), stored_poses.at({f0, camera}));
    const RayCastCamera camera1(Vkitti2Camera(), stored_poses.at({f1, camera}));
    const DepthProjectionResult stored = ProjectDepthMap(
        camera0, StoredDepth(png0), DepthKind::kPlanarZ, camera1);
    const DepthProjectionResult nearer = ProjectDepthMap(
        camera0, StoredDepth(png0, -0.005), DepthKind::kPlanarZ, camera1);
    const DepthProjectionResult farther = ProjectDepthMap(
        camera0, StoredDepth(png0, 0.005), DepthKind::kPlanarZ, camera1);
    const CorrespondenceResult exact =
        Correspondence(scene, ExactCamera(camera, f0), ExactCamera(camera, f1));
    const testing::QuantisedDepthFlowErrors errors =
        testing::CompareWithQuantisedDepthProjection(
            sample.flow, stored, nearer, farther, exact);
    EXPECT_EQ(errors.valid_off_stored, 0) << planned.key;
    EXPECT_GT(errors.valid, 1242 * 375 / 3) << planned.key;
    EXPECT_LE(errors.max_stored, 1e-4) << planned.key;
    EXPECT_LE(errors.max_excess, 0.0) << planned.key;
    compared += errors.compared;
    worst_exact = std::max(worst_exact, errors.max_exact);
    std::printf(
        "%s: covisibility %.3f, max |error| %.3g px vs stored, %.3g "
        "px vs exact\n",
        planned.key.c_str(),
        sample.meta["covisibility"].get<double>(),
        errors.max_stored,
        errors.max_exact);
  }
  EXPECT_GT(compared, 0);
  EXPECT_GT(worst_exact, 0.0);  // the centimetre rounding is visible
}

// intrinsic.txt / extrinsic.txt in the shipped text layout; extrinsic rows
// are cam_from_world (w2c), Camera_1 = Camera_0 moved 0.532725 m along x.
TEST_F(Vkitti2, SynthWritesTheNativeCameraFiles) {
  const fs::path root = SynthRoot();
  const fs::path textgt = root / "vkitti_2.0.3_textgt" / kSequence;
  std::ifstream intrinsic(textgt / "intrinsic.txt");
  std::string line;
  std::getline(intrinsic, line);
  EXPECT_EQ(line, "frame cameraID K[0,0] K[1,1] K[0,2] K[1,2]");
  std::getline(intrinsic, line);
  EXPECT_EQ(line, "0 0 725.0087 725.0087 620.5 187");
  std::ifstream extrinsic(textgt / "extrinsic.txt");
  std::getline(extrinsic, line);
  EXPECT_EQ(line,
            "frame cameraID r1,1 r1,2 r1,3 t1 r2,1 r2,2 r2,3 t2 r3,1 r3,2 "
            "r3,3 t3 0 0 0 1");
  const std::vector<Vkitti2Extrinsics> rows =
      ReadVkitti2Extrinsics(textgt / "extrinsic.txt");
  ASSERT_EQ(rows.size(), 6u);
  for (const Vkitti2Extrinsics& row : rows) {
    const Rigid3d expected =
        ExactCamera(row.camera, row.frame).cam_from_world();
    EXPECT_LT((row.matrix - expected.ToMatrix()).norm(), 1e-12);
  }
  const Vector3d offset =
      rows[1].matrix.block<3, 1>(0, 3) - rows[0].matrix.block<3, 1>(0, 3);
  EXPECT_LT((offset - Vector3d(-kBaseline, 0, 0)).norm(), 1e-12);
  EXPECT_EQ(ReadVkitti2Intrinsics(textgt / "intrinsic.txt").size(), 6u);
}

TEST_F(Vkitti2, EnumeratesKeysPassesScenesCamerasAndLayouts) {
  const fs::path root = SynthRoot();
  const auto all = Open(root);
  const std::vector<std::string> keys = testing::KeysOf(*all);
  ASSERT_EQ(keys.size(), 14u);
  EXPECT_EQ(keys[0], "vkitti2_scene01_clone_camera_0_00000_00001");
  EXPECT_EQ(keys[1], "vkitti2_scene01_clone_camera_0_00001_00002");
  EXPECT_EQ(keys[2], "vkitti2_scene01_clone_camera_0_00001_00000");
  EXPECT_EQ(keys[4], "vkitti2_scene01_clone_camera_1_00000_00001");
  EXPECT_EQ(keys[8], "vkitti2_scene01_clone_00000_l2r");
  EXPECT_EQ(keys[9], "vkitti2_scene01_clone_00000_r2l");
  EXPECT_EQ(all->Describe(2).source_paths,
            (std::vector<std::string>{
                "vkitti_2.0.3_rgb/Scene01/clone/frames/rgb/Camera_0/"
                "rgb_00001.jpg",
                "vkitti_2.0.3_rgb/Scene01/clone/frames/rgb/Camera_0/"
                "rgb_00000.jpg",
                "vkitti_2.0.3_backwardFlow/Scene01/clone/frames/backwardFlow/"
                "Camera_0/backwardFlow_00001.png"}));
  EXPECT_EQ(all->Describe(9).source_paths[2],
            "vkitti_2.0.3_depth/Scene01/clone/frames/depth/Camera_1/"
            "depth_00000.png");
  EXPECT_EQ(all->ByteOptions()["pass"], "clone");

  EXPECT_EQ(Open(root, {TaskKind::kFlow})->NumSamples(), 8u);
  EXPECT_EQ(Open(root, {TaskKind::kStereo})->NumSamples(), 6u);
  EXPECT_EQ(Open(root, {}, "Scene01")->NumSamples(), 14u);
  const auto right = Open(root, {}, "", "", "Camera_1");
  ASSERT_EQ(right->NumSamples(), 4u + 3u);
  EXPECT_EQ(testing::KeysOf(*right)[0],
            "vkitti2_scene01_clone_camera_1_00000_00001");
  EXPECT_EQ(testing::KeysOf(*right)[4], "vkitti2_scene01_clone_00000_r2l");
  EXPECT_EQ(right->Convert(4).meta["camera"], "right");
  EXPECT_EQ(Open(root, {}, "", "", "", 5)->NumSamples(), 5u);

  // Scenes or variations not under the root: nothing to convert.
  ExpectFileError([&] { Open(root, {}, "Scene02"); },
                  root.string(),
                  "holds no Virtual KITTI 2 sample");
  ExpectFileError(
      [&] { Open(root, {}, "", "fog"); }, root.string(), "variation 'fog'");

  // Another variation of every tarball: a separate --pass.
  for (const char* kind :
       {"rgb", "depth", "forwardFlow", "backwardFlow", "textgt"}) {
    const fs::path scene =
        root / (std::string("vkitti_2.0.3_") + kind) / "Scene01";
    fs::copy(
        scene / "clone", scene / "15-deg-left", fs::copy_options::recursive);
  }
  const auto rotated = Open(root, {}, "", "15-deg-left");
  ASSERT_EQ(rotated->NumSamples(), 14u);
  EXPECT_EQ(testing::KeysOf(*rotated)[0],
            "vkitti2_scene01_15_deg_left_camera_0_00000_00001");
  EXPECT_EQ(rotated->Convert(0).meta["pass"], "15-deg-left");

  // Merged tarballs: SceneXX/ directly under the root.
  const fs::path merged = root.parent_path() / "merged";
  for (const char* kind :
       {"rgb", "depth", "forwardFlow", "backwardFlow", "textgt"}) {
    fs::copy(root / (std::string("vkitti_2.0.3_") + kind),
             merged,
             fs::copy_options::recursive | fs::copy_options::skip_existing);
  }
  const auto flat = Open(merged);
  EXPECT_EQ(testing::KeysOf(*flat), keys);
  EXPECT_EQ(flat->Describe(0).source_paths[2],
            "Scene01/clone/frames/forwardFlow/Camera_0/flow_00000.png");
  EXPECT_EQ(flat->Convert(8).meta["focal_px"], kFocal);
}

TEST_F(Vkitti2, PosedEnumerationKeysCamerasAndBadExtrinsics) {
  const fs::path root = SynthRoot();
  const auto posed = Open(root, {TaskKind::kPosed});
  const std::vector<std::string> keys = testing::KeysOf(*posed);
  ASSERT_EQ(keys.size() % 2, 0u);
  std::set<std::string> unique(keys.begin(), keys.end());
  EXPECT_EQ(unique.size(), keys.size());
  size_t camera1 = 0;
  for (size_t i = 0; i < posed->NumSamples(); ++i) {
    const PlannedSample planned = posed->Describe(i);
    EXPECT_EQ(planned.task, TaskKind::kPosed);
    camera1 += planned.key.find("_camera_1_") != std::string::npos;
    // Both directions of every selected pair are samples.
    const std::string& key = planned.key;
    const std::string reverse = key.substr(0, key.size() - 11) +
                                key.substr(key.size() - 5) + "_" +
                                key.substr(key.size() - 11, 5);
    EXPECT_EQ(unique.count(reverse), 1u) << key;
    EXPECT_EQ(planned.source_paths.size(), 6u);
    EXPECT_EQ(planned.source_paths[4],
              "vkitti_2.0.3_textgt/Scene01/clone/extrinsic.txt");
  }
  EXPECT_EQ(keys[0], "vkitti2_scene01_clone_camera_0_posed_00000_00001");
  EXPECT_EQ(camera1 * 2, keys.size());
  EXPECT_EQ(Open(root, {TaskKind::kPosed}, "", "", "Camera_1")->NumSamples(),
            camera1);
  // Every task: flow (8) + stereo (6) + posed.
  ReaderOptions every;
  every.root = root;
  EXPECT_EQ(Vkitti2Reader().Open(every)->NumSamples(), 14u + keys.size());
  EXPECT_EQ(Vkitti2Reader().Open(every)->ByteOptions()["tasks"],
            nlohmann::json({"flow", "stereo", "posed"}));

  const fs::path extrinsic =
      root / "vkitti_2.0.3_textgt" / kSequence / "extrinsic.txt";
  std::string text;
  {
    std::ifstream in(extrinsic);
    text.assign(std::istreambuf_iterator<char>(in), {});
  }
  // A row with a missing value (line 3: the second data row).
  {
    std::vector<std::string> lines;
    std::istringstream in(text);
    for (std::string line; std::getline(in, line);) lines.push_back(line);
    lines[2] = lines[2].substr(0, lines[2].rfind(' '));
    std::ofstream out(extrinsic, std::ios::trunc);
    for (const std::string& line : lines) out << line << "\n";
    out.close();
    testing::ExpectPlanningReject(
        [&] { return Open(root, {TaskKind::kPosed}); },
        "extrinsic.txt",
        "line 3: expected 18 columns, found 17");
  }
  // extrinsic.txt rewritten from its original rows changed by `change`.
  auto rewrite_rows = [&](const std::function<void(
                              std::vector<Vkitti2Extrinsics> & rows)>& change) {
    std::istringstream in(text);
    std::vector<Vkitti2Extrinsics> rows = ReadVkitti2Extrinsics(in, extrinsic);
    change(rows);
    std::ostringstream out;
    WriteVkitti2Extrinsics(out, rows);
    std::ofstream(extrinsic, std::ios::trunc) << out.str() << std::flush;
  };
  // A row whose matrix is not rigid.
  {
    rewrite_rows([](std::vector<Vkitti2Extrinsics>& rows) {
      rows[2].matrix(0, 0) *= 2.0;
    });
    testing::ExpectPlanningReject(
        [&] { return Open(root, {TaskKind::kPosed}); },
        "extrinsic.txt",
        "frame 1 camera 0: not a rigid world-to-camera matrix");
    // Flow and stereo do not read extrinsic.txt.
    EXPECT_EQ(Open(root)->NumSamples(), 14u);
  }
  // A frame without a row.
  {
    rewrite_rows([](std::vector<Vkitti2Extrinsics>& rows) { rows.pop_back(); });
    testing::ExpectPlanningReject(
        [&] { return Open(root, {TaskKind::kPosed}); },
        "extrinsic.txt",
        "has no row for frame 2 camera 1");
  }
  // Without extrinsic.txt there are no posed pairs.
  fs::remove(extrinsic);
  ExpectFileError([&] { Open(root, {TaskKind::kPosed}); },
                  root.string(),
                  "holds no Virtual KITTI 2 sample");
}

TEST_F(Vkitti2, BadInputGivesFileErrorsNamingTheFile) {
  testing::ExpectEmptyRootFileError(Vkitti2Reader(),
                                    "holds no Virtual KITTI 2 scene");

  const fs::path root = SynthRoot();
  const auto source = Open(root);
  // Truncated flow PNG.
  const fs::path flow =
      FramesDir(root, "forwardFlow") / "Camera_0" / "flow_00000.png";
  fs::resize_file(flow, fs::file_size(flow) / 3);
  ExpectFileError([&] { source->Convert(0); }, "flow_00000.png", "");
  // An 8-bit depth PNG.
  const fs::path depth =
      FramesDir(root, "depth") / "Camera_0" / "depth_00000.png";
  WriteFileBytes(depth, EncodePng(cv::Mat(375, 1242, CV_8UC1, 7)));
  ExpectFileError([&] { source->Convert(8); },
                  "depth_00000.png",
                  "must be a 16-bit 1-channel PNG");
  // Missing right image of a stereo pair.
  fs::remove(root / "vkitti_2.0.3_rgb" / kSequence / "frames" / "rgb" /
             "Camera_1" / "rgb_00001.jpg");
  ExpectFileError([&] { source->Convert(10); }, "rgb_00001.jpg", "");

  // intrinsic.txt: stereo needs it, flow goes on without K.
  const fs::path intrinsic =
      root / "vkitti_2.0.3_textgt" / kSequence / "intrinsic.txt";
  fs::rename(intrinsic, root / "intrinsic_backup.txt");
  const auto without = Open(root);
  ExpectFileError(
      [&] { without->Convert(13); }, "intrinsic.txt", "stereo needs fx");
  const Sample flow_only = without->Convert(1);
  EXPECT_FALSE(flow_only.meta.contains("K0"));
  // A broken intrinsic.txt is reported by every sample.
  WriteFileBytes(intrinsic,
                 AsBytes(std::string("frame cameraID K[0,0] "
                                     "K[1,1] K[0,2] K[1,2]\n"
                                     "0 0 725.0087 x 620.5 187\n")));
  const auto broken = Open(root);
  ExpectFileError([&] { broken->Convert(1); }, "intrinsic.txt", "");
  ExpectFileError([&] { broken->Convert(13); }, "intrinsic.txt", "");
}

// Depth codes: 65535 (sky) and 0 give no disparity; 1 m gives f B = 386.2 px;
// 0.15 m gives 2575 px, at or beyond the flow bound 2 max(1242, 375) = 2484,
// and is dropped (0.3 m, 1287 px, is valid: RAFT's 1000 px would drop it).
TEST_F(Vkitti2, DepthCodes) {
  const fs::path root = SynthRoot();
  cv::Mat raw(375, 1242, CV_16UC1, cv::Scalar(400));
  raw.at<uint16_t>(0, 0) = 65535;
  raw.at<uint16_t>(0, 1) = 0;
  raw.at<uint16_t>(0, 2) = 100;
  raw.at<uint16_t>(0, 3) = 15;
  raw.at<uint16_t>(0, 5) = 30;
  raw.at<uint16_t>(0, 4) = 65534;
  WriteFileBytes(FramesDir(root, "depth") / "Camera_0" / "depth_00000.png",
                 EncodePng(raw));
  const auto source = Open(root, {TaskKind::kStereo}, "", "", "Camera_0");
  const Sample sample = source->Convert(0);
  ASSERT_EQ(sample.key, "vkitti2_scene01_clone_00000_l2r");
  const cv::Mat& valid = sample.flow.valid;
  EXPECT_EQ(valid.at<uint8_t>(0, 0), kInvalid);
  EXPECT_EQ(valid.at<uint8_t>(0, 1), kInvalid);
  EXPECT_EQ(valid.at<uint8_t>(0, 2), kValid);
  EXPECT_FLOAT_EQ(sample.flow.flow.at<cv::Vec2f>(0, 2)[0],
                  static_cast<float>(-kFocal * kBaseline / 1.0));
  EXPECT_EQ(valid.at<uint8_t>(0, 3), kInvalid);
  EXPECT_EQ(valid.at<uint8_t>(0, 5), kValid);
  EXPECT_EQ(sample.meta["flow_bound_px"], 2484.0);
  EXPECT_EQ(sample.meta["flow_bound_invalidated"], 1);
  EXPECT_EQ(valid.at<uint8_t>(0, 4), kValid);  // 655.34 m: real geometry
  EXPECT_FLOAT_EQ(sample.flow.flow.at<cv::Vec2f>(5, 5)[0],
                  static_cast<float>(-kFocal * kBaseline / 4.0));
}

}  // namespace
}  // namespace panconvert
