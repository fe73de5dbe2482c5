#include "readers/dynamic_replica.h"

#include "core/pose.h"
#include "formats/file_error.h"
#include "formats/test_util.h"
#include "readers/reader_test_util.h"
#include "synth/dynamic_replica.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <set>
#include <zlib.h>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::Choices;
using testing::ExpectFileError;

constexpr uint64_t kSeed = 0;
constexpr int kFrames = 3;
const char* const kSequence = "raycast000-3_obj";
const char* const kPrefix = "dynamic_replica_raycast000_3_obj";

// ---------------------------------------------------------------------------
// Independent routes: zlib's gz* file API (not the reader's inflate loop),
// OpenCV's own PNG decode and a bit-level float16 decode written here.

json ReadIndexIndependently(const fs::path& path) {
  gzFile file = gzopen(path.c_str(), "rb");
  EXPECT_NE(file, nullptr) << path;
  std::string text;
  char buffer[1 << 15];
  int n = 0;
  while ((n = gzread(file, buffer, sizeof(buffer))) > 0) text.append(buffer, n);
  gzclose(file);
  return json::parse(text);
}

void WriteIndex(const fs::path& path, const json& records) {
  gzFile file = gzopen(path.c_str(), "wb");
  ASSERT_NE(file, nullptr);
  const std::string text = records.dump();
  ASSERT_EQ(gzwrite(file, text.data(), static_cast<unsigned>(text.size())),
            static_cast<int>(text.size()));
  gzclose(file);
}

double HalfBits(uint16_t h) {
  const int sign = (h >> 15) ? -1 : 1;
  const int exponent = (h >> 10) & 0x1f;
  const int mantissa = h & 0x3ff;
  if (exponent == 0) return sign * std::ldexp(mantissa, -24);
  if (exponent == 31) {
    return mantissa == 0 ? sign * std::numeric_limits<double>::infinity()
                         : std::numeric_limits<double>::quiet_NaN();
  }
  return sign * std::ldexp(1024 + mantissa, exponent - 25);
}

cv::Mat HalfPng(const fs::path& path) {
  const cv::Mat raw = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(raw.type(), CV_16UC1) << path;
  cv::Mat out(raw.size(), CV_64FC1);
  for (int y = 0; y < raw.rows; ++y) {
    for (int x = 0; x < raw.cols; ++x) {
      out.at<double>(y, x) = HalfBits(raw.at<uint16_t>(y, x));
    }
  }
  return out;
}

// The authors' conversion, restated from PyTorch3D's
// _opencv_from_cameras_projection and dynamic_stereo's _get_pytorch3d_camera:
// negate the first two columns of R and the first two entries of T, then R_cv
// = R^T, t_cv = T; f_px = f s, c_px = (W/2, H/2) - p s (s = min(W, H) / 2 for
// ndc_isotropic), in PyTorch3D screen space (pixel centres at i + 0.5), so
// our integer-centre c = c_px - 0.5.
RayCastCamera AuthorsCamera(const json& record) {
  const json& vp = record["viewpoint"];
  EXPECT_EQ(vp["intrinsics_format"], "ndc_isotropic");
  Matrix3d r;
  Vector3d t;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r(i, j) = vp["R"][i][j].get<double>();
    t[i] = vp["T"][i].get<double>();
  }
  r.col(0) *= -1.0;
  r.col(1) *= -1.0;
  t[0] *= -1.0;
  t[1] *= -1.0;
  const int h = record["image"]["size"][0];
  const int w = record["image"]["size"][1];
  const double s = std::min(w, h) / 2.0;
  PinholeCamera camera;
  camera.width = w;
  camera.height = h;
  camera.fx = vp["focal_length"][0].get<double>() * s;
  camera.fy = vp["focal_length"][1].get<double>() * s;
  camera.cx = w / 2.0 - vp["principal_point"][0].get<double>() * s - 0.5;
  camera.cy = h / 2.0 - vp["principal_point"][1].get<double>() * s - 0.5;
  return RayCastCamera(camera, Rigid3d{r.transpose(), t});
}

// The generator's cameras by their own definition (synth: 640 x 360, f 480,
// principal point NDC (0.02, -0.03), right = left + 0.1 along +x).
StereoRig GeneratorRig(int frame) {
  PinholeCamera camera;
  camera.width = 640;
  camera.height = 360;
  camera.fx = camera.fy = 480.0;
  camera.cx = 320.0 - 0.02 * 180.0 - 0.5;
  camera.cy = 180.0 + 0.03 * 180.0 - 0.5;
  StereoRig rig;
  rig.camera = camera;
  rig.left_from_world =
      SynthTrajectory(kSeed, 0, kFrames, DynamicReplicaSynthMotion())[frame];
  rig.baseline = 0.1;
  return rig;
}

// One synthetic dataset per test binary; tests get a copy.
fs::path SynthRoot() {
  return testing::CopyOfSynthTree(
      DynamicReplicaReader(),
      testing::TestDir() / DynamicReplicaReader().name(),
      kSeed,
      /*frames=*/kFrames,
      /*sequences=*/1);
}

fs::path IndexFile(const fs::path& root) {
  return root / "valid" / "frame_annotations_valid.jgz";
}

constexpr testing::ReaderOpener Open(&DynamicReplicaReader);

// Records by (camera, frame).
std::map<std::pair<std::string, int>, json> RecordsByView(const json& index) {
  std::map<std::pair<std::string, int>, json> out;
  for (const json& r : index) {
    out[{r["camera_name"].get<std::string>(), r["frame_number"].get<int>()}] =
        r;
  }
  return out;
}

using DynamicReplica = testing::TestRemovingItsDir;

// ---------------------------------------------------------------------------

// The synthetic index mirrors the real records: field names of Implicitron's
// FrameAnnotation plus camera_name and the flow fields of the notebook.
TEST_F(DynamicReplica, SynthWritesTheNativeIndex) {
  const fs::path root = SynthRoot();
  const json index = ReadIndexIndependently(IndexFile(root));
  ASSERT_EQ(index.size(), 2u * kFrames);
  // All left frames, then all right frames.
  EXPECT_EQ(index[0]["camera_name"], "left");
  EXPECT_EQ(index[kFrames]["camera_name"], "right");
  for (const json& r : index) {
    for (const char* field : {"sequence_name",
                              "frame_number",
                              "frame_timestamp",
                              "image",
                              "depth",
                              "mask",
                              "viewpoint",
                              "camera_name",
                              "flow_forward",
                              "flow_forward_mask",
                              "flow_backward",
                              "flow_backward_mask",
                              "trajectories"}) {
      EXPECT_TRUE(r.contains(field)) << field;
    }
    EXPECT_EQ(r["sequence_name"], kSequence);
    EXPECT_EQ(r["image"]["size"], json::array({360, 640}));
    EXPECT_EQ(r["depth"]["scale_adjustment"], 1.0);
    for (const char* field : {"R", "T", "focal_length", "principal_point"}) {
      EXPECT_TRUE(r["viewpoint"].contains(field)) << field;
    }
    const int f = r["frame_number"];
    EXPECT_EQ(r["flow_forward"].is_null(), f == kFrames - 1);
    EXPECT_EQ(r["flow_backward"].is_null(), f == 0);
    EXPECT_TRUE(fs::is_regular_file(root / "valid" /
                                    r["image"]["path"].get<std::string>()));
  }
}

// Flow: the converted flow equals the stored float16 values bit for bit
// (decoded here independently) where the stored mask is non-zero, and is
// invalid elsewhere; against the exact ray-cast correspondence it is within
// the float16 rounding |delta| <= max(|u| 2^-11, 2^-25) per component, and
// the validity is exactly the ray caster's kValid (the generator's mask).
TEST_F(DynamicReplica, FlowMatchesTheStoredHalfsAndTheExactGeometry) {
  const fs::path root = SynthRoot();
  const auto source = Open(root, Choices().Tasks({TaskKind::kFlow}));
  ASSERT_EQ(source->NumSamples(), 2u * 2u * (kFrames - 1));
  const Scene scene = MakeSynthScene(kSeed);
  int64_t compared = 0;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const PlannedSample planned = source->Describe(i);
    const Sample sample = source->Convert(i);
    const std::string camera = sample.meta["camera"];
    // Frames from the key: ..._<camera>_<f0>_<f1>.
    const int f0 = std::stoi(planned.key.substr(planned.key.size() - 9, 4));
    const int f1 = std::stoi(planned.key.substr(planned.key.size() - 4));
    ASSERT_EQ(std::abs(f0 - f1), 1) << planned.key;
    EXPECT_FALSE(sample.meta["reverse_key"].get<std::string>().empty());
    const cv::Mat packed = HalfPng(root / planned.source_paths[2]);
    const cv::Mat mask = cv::imread((root / planned.source_paths[3]).string(),
                                    cv::IMREAD_UNCHANGED);
    ASSERT_EQ(packed.cols, 2 * 640);
    const StereoRig rig0 = GeneratorRig(f0);
    const StereoRig rig1 = GeneratorRig(f1);
    const bool left = camera == "left";
    const CorrespondenceResult truth =
        Correspondence(scene,
                       left ? rig0.Left() : rig0.Right(),
                       left ? rig1.Left() : rig1.Right());
    double max_stored = 0.0, max_bound_excess = -1.0;
    for (int y = 0; y < 360; ++y) {
      for (int x = 0; x < 640; ++x) {
        const double u = packed.at<double>(y, x);
        const double v = packed.at<double>(y, x + 640);
        const bool expect_valid = mask.at<uint8_t>(y, x) != 0 &&
                                  std::isfinite(u) && std::isfinite(v) &&
                                  std::abs(u) < 1000 && std::abs(v) < 1000;
        const bool valid = sample.flow.valid.at<uint8_t>(y, x) == kValid;
        ASSERT_EQ(valid, expect_valid) << planned.key << " " << x << "," << y;
        const bool true_valid =
            static_cast<CorrespondenceStatus>(truth.status.at<uint8_t>(y, x)) ==
            CorrespondenceStatus::kValid;
        ASSERT_EQ(valid, true_valid) << planned.key << " " << x << "," << y;
        const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
        if (!valid) {
          ASSERT_EQ(f, cv::Vec2f(0.f, 0.f));
          continue;
        }
        ++compared;
        max_stored =
            std::max({max_stored, std::abs(f[0] - u), std::abs(f[1] - v)});
        const cv::Vec2d g = truth.flow.at<cv::Vec2d>(y, x);
        for (int c = 0; c < 2; ++c) {
          const double bound = std::max(std::abs(g[c]) * std::ldexp(1.0, -11),
                                        std::ldexp(1.0, -25)) +
                               1e-9;
          max_bound_excess =
              std::max(max_bound_excess, std::abs(f[c] - g[c]) - bound);
        }
      }
    }
    EXPECT_EQ(max_stored, 0.0) << planned.key;
    EXPECT_LE(max_bound_excess, 0.0) << planned.key;
  }
  EXPECT_GT(compared, int64_t{8} * 640 * 360 / 2);
}

// Stereo, the camera conversion against the authors' definition: the stored
// left depth reprojected into the right view with cameras converted by the
// authors' formulas (AuthorsCamera, restated independently of the reader)
// matches the synth's exact stereo ground truth (StereoDisparity) within the
// float16 depth bound |delta d| <= d 2^-11 / (1 - 2^-11), and the reader's
// l2r / r2l flow equals that reprojection to 1e-4 px.
TEST_F(DynamicReplica, StereoMatchesTheAuthorsCamerasAndTheExactDisparity) {
  const fs::path root = SynthRoot();
  const auto records = RecordsByView(ReadIndexIndependently(IndexFile(root)));
  const auto source = Open(root, Choices().Tasks({TaskKind::kStereo}));
  ASSERT_EQ(source->NumSamples(), 2u * kFrames);
  const Scene scene = MakeSynthScene(kSeed);
  const double half_bound = std::ldexp(1.0, -11) / (1.0 - std::ldexp(1.0, -11));
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const PlannedSample planned = source->Describe(i);
    const Sample sample = source->Convert(i);
    const bool left = sample.meta["reference"] == "left";
    const int f = std::stoi(planned.key.substr(planned.key.size() - 8, 4));
    EXPECT_EQ(planned.key,
              std::string(kPrefix) + "_000" + std::to_string(f) +
                  (left ? "_l2r" : "_r2l"));
    const json& r0 = records.at({left ? "left" : "right", f});
    const json& r1 = records.at({left ? "right" : "left", f});
    const RayCastCamera camera0 = AuthorsCamera(r0);
    const RayCastCamera camera1 = AuthorsCamera(r1);
    EXPECT_NEAR(sample.meta["baseline"].get<double>(), 0.1, 1e-12);
    EXPECT_NEAR(sample.meta["focal_px"].get<double>(), 480.0, 1e-12);
    const cv::Mat depth =
        HalfPng(root / "valid" / r0["depth"]["path"].get<std::string>());
    const DepthProjectionResult projected =
        ProjectDepthMap(camera0, depth, DepthKind::kPlanarZ, camera1);
    const StereoResult exact = StereoDisparity(
        scene,
        GeneratorRig(f),
        left ? StereoReference::kLeft : StereoReference::kRight);
    double max_reader = 0.0, max_excess = -1.0;
    int64_t compared = 0;
    for (int y = 0; y < 360; ++y) {
      for (int x = 0; x < 640; ++x) {
        const double z = depth.at<double>(y, x);
        const bool valid = sample.flow.valid.at<uint8_t>(y, x) == kValid;
        ASSERT_EQ(valid, std::isfinite(z) && z >= 1e-5) << x << "," << y;
        if (!valid) continue;
        const auto status = static_cast<CorrespondenceStatus>(
            projected.status.at<uint8_t>(y, x));
        ASSERT_TRUE(status == CorrespondenceStatus::kValid ||
                    status == CorrespondenceStatus::kOutOfView);
        const cv::Vec2f flow = sample.flow.flow.at<cv::Vec2f>(y, x);
        const cv::Vec2d g = projected.flow.at<cv::Vec2d>(y, x);
        max_reader = std::max(
            {max_reader, std::abs(flow[0] - g[0]), std::abs(flow[1] - g[1])});
        // The reprojection with the authors' cameras against the exact
        // geometric flow of the rig (u = -d left, +d right; v = 0), wherever
        // the surface point is in front of the other camera.
        const auto exact_status = static_cast<CorrespondenceStatus>(
            exact.correspondence.status.at<uint8_t>(y, x));
        if (exact_status != CorrespondenceStatus::kValid &&
            exact_status != CorrespondenceStatus::kOccluded &&
            exact_status != CorrespondenceStatus::kOutOfView) {
          continue;
        }
        const cv::Vec2d e = exact.correspondence.flow.at<cv::Vec2d>(y, x);
        const double d = std::abs(e[0]);
        max_excess =
            std::max(max_excess, std::abs(g[0] - e[0]) - d * half_bound - 1e-9);
        max_excess = std::max(max_excess, std::abs(g[1]) - 1e-9);
        ++compared;
      }
    }
    EXPECT_LE(max_reader, 1e-4) << planned.key;
    EXPECT_LE(max_excess, 0.0) << planned.key;
    EXPECT_GT(compared, 640 * 360 / 2) << planned.key;
  }
}

// The unflipped reading of the records (monst3r: c2w = [R^T | -R^T T], i.e.
// w2c = [R | T] used as OpenCV) does not reproduce the rig the authors'
// formulas give.
TEST_F(DynamicReplica, TheUnflippedCameraReadingMissesTheRig) {
  const fs::path root = SynthRoot();
  const auto records = RecordsByView(ReadIndexIndependently(IndexFile(root)));
  const json& r0 = records.at({"left", 0});
  const json& r1 = records.at({"right", 0});
  auto unflipped = [](const json& record, const RayCastCamera& reference) {
    Matrix3d r;
    Vector3d t;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) r(i, j) = record["viewpoint"]["R"][i][j];
      t[i] = record["viewpoint"]["T"][i];
    }
    return RayCastCamera(reference.camera(), Rigid3d{r, t});
  };
  const RayCastCamera authors0 = AuthorsCamera(r0);
  const RayCastCamera authors1 = AuthorsCamera(r1);
  const RayCastCamera wrong0 = unflipped(r0, authors0);
  const RayCastCamera wrong1 = unflipped(r1, authors1);
  const Vector3d point =
      authors0.PointFromDepth(320, 180, 2.0, DepthKind::kPlanarZ);
  const Vector2d right = authors1.ProjectPoint(point).pixel;
  const Vector3d wrong_point =
      wrong0.PointFromDepth(320, 180, 2.0, DepthKind::kPlanarZ);
  const PointProjection wrong_right = wrong1.ProjectPoint(wrong_point);
  EXPECT_GT((wrong_right.pixel - right).norm(), 5.0);
}

// Posed pairs: flow from the stored depth + converted cameras against the ray
// caster's projection of the same stored depth between the authors' cameras
// (1e-4 px), valid only where that projection is in view, and the occlusion
// decision against the ray caster's visibility.
TEST_F(DynamicReplica, PosedPairsMatchTheRayCastProjectionOfTheStoredDepth) {
  const fs::path root = SynthRoot();
  const auto records = RecordsByView(ReadIndexIndependently(IndexFile(root)));
  const auto source = Open(root, Choices().Tasks({TaskKind::kPosed}));
  ASSERT_GT(source->NumSamples(), 0u);
  EXPECT_EQ(source->NumSamples() % 2, 0u);
  const Scene scene = MakeSynthScene(kSeed);
  testing::PosedFlowAgreement total;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const PlannedSample planned = source->Describe(i);
    EXPECT_EQ(planned.task, TaskKind::kPosed);
    EXPECT_NE(planned.key.find("_posed_"), std::string::npos);
    const Sample sample = source->Convert(i);
    ASSERT_TRUE(sample.meta.contains("T_10"));
    EXPECT_FALSE(sample.meta["reverse_key"].get<std::string>().empty());
    const std::string camera = sample.meta["camera"];
    const int f0 = std::stoi(planned.key.substr(planned.key.size() - 9, 4));
    const int f1 = std::stoi(planned.key.substr(planned.key.size() - 4));
    const json& r0 = records.at({camera, f0});
    const json& r1 = records.at({camera, f1});
    const cv::Mat depth0 =
        HalfPng(root / "valid" / r0["depth"]["path"].get<std::string>());
    const RayCastCamera camera0 = AuthorsCamera(r0);
    const RayCastCamera camera1 = AuthorsCamera(r1);
    total += testing::ExpectPosedFlowIsTheStoredDepthProjection(
        sample.flow, planned.key, scene, depth0, camera0, camera1);
  }
  std::printf(
      "posed: %zu samples, %lld valid pixels, occlusion agreement %.5f\n",
      source->NumSamples(),
      static_cast<long long>(total.compared),
      static_cast<double>(total.agree) / total.geometry);
  EXPECT_GE(static_cast<double>(total.agree) / total.geometry, 0.99);
}

TEST_F(DynamicReplica, EnumeratesKeysTasksCamerasSplitsAndLimits) {
  const fs::path root = SynthRoot();
  const auto all =
      Open(root, Choices().Tasks({TaskKind::kFlow, TaskKind::kStereo}));
  const std::string p = kPrefix;
  const std::vector<std::string> expected = {p + "_left_0000_0001",
                                             p + "_left_0001_0002",
                                             p + "_left_0001_0000",
                                             p + "_left_0002_0001",
                                             p + "_right_0000_0001",
                                             p + "_right_0001_0002",
                                             p + "_right_0001_0000",
                                             p + "_right_0002_0001",
                                             p + "_0000_l2r",
                                             p + "_0000_r2l",
                                             p + "_0001_l2r",
                                             p + "_0001_r2l",
                                             p + "_0002_l2r",
                                             p + "_0002_r2l"};
  EXPECT_EQ(testing::KeysOf(*all), expected);
  const Sample first = all->Convert(0);
  EXPECT_EQ(first.meta["reverse_key"], p + "_left_0001_0000");
  EXPECT_EQ(first.meta["split"], "valid");
  EXPECT_EQ(first.meta["dataset"], "dynamic_replica");
  EXPECT_EQ(first.image0_ext, "png");
  EXPECT_EQ(all->Convert(8).meta["reverse_key"], p + "_0000_r2l");
  // Camera selection: left flows and l2r only.
  const auto left = Open(root, Choices().Split("valid").Camera("left"));
  for (const std::string& key : testing::KeysOf(*left)) {
    EXPECT_EQ(key.find("_right_"), std::string::npos) << key;
    EXPECT_EQ(key.find("_r2l"), std::string::npos) << key;
  }
  EXPECT_EQ(Open(root, Choices().Tasks({TaskKind::kFlow}).Camera("left"))
                ->NumSamples(),
            4u);
  EXPECT_EQ(Open(root, Choices().Tasks({TaskKind::kStereo}).Camera("right"))
                ->NumSamples(),
            3u);
  EXPECT_EQ(Open(root, Choices().Limit(3))->NumSamples(), 3u);
  ExpectFileError([&] { Open(root, Choices().Split("train")); },
                  "dynamic_replica",
                  "holds no train/frame_annotations_train.jgz");
  // A record without flow fields (the last frame) yields no flow; a forward
  // flow towards a frame the index lacks is skipped.
  json index = ReadIndexIndependently(IndexFile(root));
  index.erase(index.begin() + 2);  // left frame 2
  WriteIndex(IndexFile(root), index);
  const auto fewer =
      Open(root, Choices().Tasks({TaskKind::kFlow}).Camera("left"));
  EXPECT_EQ(
      testing::KeysOf(*fewer),
      (std::vector<std::string>{p + "_left_0000_0001", p + "_left_0001_0000"}));
  EXPECT_EQ(Open(root, Choices().Tasks({TaskKind::kStereo}))->NumSamples(), 4u);
}

TEST_F(DynamicReplica, BadInputGivesFileErrorsNamingTheFile) {
  testing::ExpectEmptyRootFileError(DynamicReplicaReader(),
                                    "holds no Dynamic Replica index");

  const fs::path root = SynthRoot();
  const fs::path index_path = IndexFile(root);
  const json index = ReadIndexIndependently(index_path);
  // Missing and malformed fields name the record.
  json broken = index;
  broken[1]["viewpoint"].erase("R");
  WriteIndex(index_path, broken);
  testing::ExpectPlanningReject(
      [&] { return Open(root); },
      "frame_annotations_valid.jgz",
      "record 1 (sequence raycast000-3_obj frame 1 left): missing "
      "field viewpoint.R");
  broken = index;
  broken[0]["viewpoint"]["intrinsics_format"] = "screen";
  WriteIndex(index_path, broken);
  testing::ExpectPlanningReject([&] { return Open(root); },
                                "frame_annotations_valid.jgz",
                                "unknown intrinsics_format 'screen'");
  broken = index;
  broken[0]["viewpoint"]["R"][0][0] = 2.0;
  WriteIndex(index_path, broken);
  testing::ExpectPlanningReject([&] { return Open(root); },
                                "frame_annotations_valid.jgz",
                                "is not a rotation");
  broken = index;
  broken[0]["image"]["path"] = "../../etc/passwd";
  WriteIndex(index_path, broken);
  testing::ExpectPlanningReject([&] { return Open(root); },
                                "frame_annotations_valid.jgz",
                                "leaves the split");
  broken = index;
  broken[3] = broken[0];
  WriteIndex(index_path, broken);
  testing::ExpectPlanningReject(
      [&] { return Open(root); },
      "frame_annotations_valid.jgz",
      "are both sequence raycast000-3_obj frame 0 left");
  // Truncated gzip, and gzip of something that is not JSON.
  WriteIndex(index_path, index);
  const uint64_t size = fs::file_size(index_path);
  fs::resize_file(index_path, size / 2);
  testing::ExpectPlanningReject([&] { return Open(root); },
                                "frame_annotations_valid.jgz",
                                "gzip stream is truncated");
  {
    gzFile file = gzopen(index_path.c_str(), "wb");
    gzputs(file, "{not json");
    gzclose(file);
  }
  testing::ExpectPlanningReject([&] { return Open(root); },
                                "frame_annotations_valid.jgz",
                                "is not valid JSON");

  // Through Convert: truncated flow PNG, a mask of the wrong size, a missing
  // right image, a non-rectified rig.
  WriteIndex(index_path, index);
  const auto source =
      Open(root, Choices().Tasks({TaskKind::kFlow, TaskKind::kStereo}));
  const fs::path flow = root / source->Describe(0).source_paths[2];
  const fs::path mask = root / source->Describe(1).source_paths[3];
  fs::resize_file(flow, fs::file_size(flow) / 2);
  ExpectFileError([&] { source->Convert(0); }, flow.filename().string(), "");
  cv::imwrite(mask.string(), cv::Mat::zeros(10, 10, CV_8UC1));
  ExpectFileError([&] { source->Convert(1); },
                  mask.filename().string(),
                  "flow mask is 10x10 but the flow is 640x360");
  const fs::path right_image = root / source->Describe(8).source_paths[1];
  fs::remove(right_image);
  ExpectFileError(
      [&] { source->Convert(8); }, right_image.filename().string(), "");
  broken = index;
  broken[kFrames + 2]["viewpoint"]["T"][1] =
      broken[kFrames + 2]["viewpoint"]["T"][1].get<double>() + 0.05;
  WriteIndex(index_path, broken);
  const auto tilted = Open(root, Choices().Tasks({TaskKind::kStereo}));
  EXPECT_THROW(tilted->Convert(4), SampleError);
}

}  // namespace
}  // namespace panconvert
