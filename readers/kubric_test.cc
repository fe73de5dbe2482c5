#include "readers/kubric.h"

#include "formats/file_error.h"
#include "formats/test_util.h"
#include "formats/tf_example.h"
#include "formats/tfrecord.h"
#include "readers/reader_test_util.h"
#include "synth/kubric.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <limits>
#include <map>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using testing::ExpectFileError;

constexpr uint64_t kSeed = 11;
constexpr int kFrames = 3;
constexpr int kSize = 512;

// The synthetic dataset is rendered once for the suite; tests that change
// files work on a copy.
class Kubric : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ =
        new fs::path(fs::temp_directory_path() /
                     ("panconvert_kubric_test_" + std::to_string(::getpid())));
    fs::remove_all(*dir_);
    SynthOptions options;
    options.out = *dir_ / "synth";
    options.seed = kSeed;
    options.sequences = 2;  // video_0000 in pixels, video_0001 normalised
    options.frames = kFrames;
    KubricReader().Synth(options);
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }
  static fs::path Root() { return *dir_ / "synth"; }
  // A copy of the synthetic root to modify.
  static fs::path CopyRoot(const std::string& name) {
    const fs::path copy = *dir_ / name;
    fs::remove_all(copy);
    fs::copy(Root(), copy, fs::copy_options::recursive);
    return copy;
  }
  static std::unique_ptr<SampleSource> Open(const fs::path& root,
                                            std::set<TaskKind> tasks = {},
                                            const std::string& pass = "") {
    return testing::OpenReader(
        KubricReader(),
        root,
        testing::Choices{}.Tasks(std::move(tasks)).Pass(pass));
  }

 private:
  static fs::path* dir_;
};
fs::path* Kubric::dir_ = nullptr;

// ---- Independent reads of the stored files.

// Uncompressed little-endian classic TIFF, float32, one sample per pixel, in
// strips: read from StripOffsets / RowsPerStrip (not through OpenCV).
cv::Mat ReadTiffIndependently(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::vector<uint8_t> b((std::istreambuf_iterator<char>(in)),
                         std::istreambuf_iterator<char>());
  EXPECT_GE(b.size(), 8u);
  EXPECT_EQ(b[0], 'I');
  auto u16 = [&](size_t at) { return uint32_t(b.at(at) | b.at(at + 1) << 8); };
  auto u32 = [&](size_t at) {
    return uint32_t(b.at(at)) | uint32_t(b.at(at + 1)) << 8 |
           uint32_t(b.at(at + 2)) << 16 | uint32_t(b.at(at + 3)) << 24;
  };
  const uint32_t ifd = u32(4);
  uint32_t width = 0, height = 0, rows_per_strip = 0, compression = 0;
  uint32_t strips = 0, strip_type = 0, strip_value = 0;
  for (uint32_t i = 0; i < u16(ifd); ++i) {
    const size_t at = ifd + 2 + 12 * i;
    const uint32_t tag = u16(at), type = u16(at + 2), count = u32(at + 4);
    const uint32_t value = type == 3 ? u16(at + 8) : u32(at + 8);
    if (tag == 256) width = value;
    if (tag == 257) height = value;
    if (tag == 259) compression = value;
    if (tag == 278) rows_per_strip = value;
    if (tag == 273) {
      strips = count;
      strip_type = type;
      strip_value = u32(at + 8);
    }
  }
  EXPECT_EQ(compression, 1u) << path;
  cv::Mat out(height, width, CV_32FC1);
  for (uint32_t s = 0; s < strips; ++s) {
    const uint32_t offset = strips == 1
                                ? strip_value
                                : (strip_type == 3 ? u16(strip_value + 2 * s)
                                                   : u32(strip_value + 4 * s));
    for (uint32_t r = 0; r < rows_per_strip; ++r) {
      const uint32_t row = s * rows_per_strip + r;
      if (row >= height) break;
      std::memcpy(out.ptr<float>(row),
                  b.data() + offset + size_t{4} * width * r,
                  size_t{4} * width);
    }
  }
  return out;
}

struct TestCamera {
  PinholeCamera pinhole;
  std::vector<Rigid3d> cam_from_world;
};

// metadata.json by hand: fx = focal / sensor_width * W; c2w = (R(q), p) in
// Blender axes; OpenCV camera = Blender camera with y and z flipped.
TestCamera ReadCameraIndependently(const fs::path& video) {
  std::ifstream in(video / "metadata.json");
  const json camera = json::parse(in)["camera"];
  TestCamera out;
  out.pinhole.width = out.pinhole.height = kSize;
  out.pinhole.fx = out.pinhole.fy = camera["focal_length"].get<double>() /
                                    camera["sensor_width"].get<double>() *
                                    kSize;
  out.pinhole.cx = out.pinhole.cy = (kSize - 1) / 2.0;
  for (size_t i = 0; i < camera["positions"].size(); ++i) {
    const json& q = camera["quaternions"][i];
    const json& p = camera["positions"][i];
    const Eigen::Quaterniond quaternion(q[0].get<double>(),
                                        q[1].get<double>(),
                                        q[2].get<double>(),
                                        q[3].get<double>());
    Matrix3d world_from_cv = quaternion.normalized().toRotationMatrix();
    world_from_cv.col(1) *= -1.0;
    world_from_cv.col(2) *= -1.0;
    const Vector3d centre(
        p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
    Rigid3d pose;
    pose.rotation = world_from_cv.transpose();
    pose.translation = -(world_from_cv.transpose() * centre);
    out.cam_from_world.push_back(pose);
  }
  return out;
}

json ReadRanges(const fs::path& video) {
  std::ifstream in(video / "data_ranges.json");
  return json::parse(in);
}

// Stored flow as (u, v) pixels: R = delta row, G = delta column.
cv::Mat DecodeFlowIndependently(const fs::path& png,
                                const json& range,
                                double scale) {
  const cv::Mat raw = cv::imread(png.string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(raw.type(), CV_16UC3) << png;
  const double lo = range["min"].get<double>();
  const double hi = range["max"].get<double>();
  cv::Mat flow(raw.size(), CV_64FC2);
  for (int y = 0; y < raw.rows; ++y) {
    for (int x = 0; x < raw.cols; ++x) {
      const cv::Vec3w v = raw.at<cv::Vec3w>(y, x);
      flow.at<cv::Vec2d>(y, x) =
          cv::Vec2d(scale * (v[1] / 65535.0 * (hi - lo) + lo),
                    scale * (v[2] / 65535.0 * (hi - lo) + lo));
    }
  }
  return flow;
}

int FrameOf(const std::string& path) {
  const size_t at = path.rfind('_');
  return std::stoi(path.substr(at + 1, 5));
}

// Flow samples vs (1) the stored PNG decoded by hand (<= 1e-4 px), and (2)
// the exact ray-cast correspondence of the cameras in metadata.json within
// the quantisation bound: write_flow_batch truncates (flow - min) * 65535 /
// (max - min) to an integer, so the stored value lies within one step
// (max - min) / 65535 below the true one (times W or H for normalised
// units), plus float32 rounding of the encoder (1 % of a step) and of the
// flow itself (1e-4 px).
TEST_F(Kubric, FlowMatchesStoredValuesAndExactGeometry) {
  const auto source = Open(Root(), {TaskKind::kFlow});
  ASSERT_EQ(source->NumSamples(), 2u * 2 * (kFrames - 1));
  const Scene scene = MakeSynthScene(kSeed);
  std::map<std::string, TestCamera> cameras;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const Sample sample = source->Convert(i);
    const json& meta = sample.meta;
    const bool normalized = meta["flow_unit_stored"] == "normalized";
    const std::string video = sample.key.substr(7, 10);  // video_000N
    EXPECT_EQ(normalized, video == "video_0001") << sample.key;
    const fs::path video_dir = Root() / video;
    if (!cameras.count(video)) {
      cameras[video] = ReadCameraIndependently(video_dir);
    }
    const TestCamera& camera = cameras[video];
    const std::vector<std::string> paths = meta["sources"];
    const int f0 = FrameOf(paths[0]);
    const int f1 = FrameOf(paths[1]);
    const bool forward = meta["direction"] == "forward";
    EXPECT_EQ(f1, forward ? f0 + 1 : f0 - 1);
    const json range =
        ReadRanges(video_dir)[forward ? "forward_flow" : "backward_flow"];
    const double scale = normalized ? kSize : 1.0;
    const cv::Mat stored = DecodeFlowIndependently(
        Root() / paths[2], range, (forward ? 1.0 : -1.0) * scale);
    const cv::Mat distance = ReadTiffIndependently(
        video_dir / ("depth_0000" + std::to_string(f0) + ".tiff"));
    const double step =
        (range["max"].get<double>() - range["min"].get<double>()) / 65535.0 *
        scale;
    const double bound = 1.01 * step + 1e-4;
    const RayCastCamera cam0(camera.pinhole, camera.cam_from_world[f0]);
    const RayCastCamera cam1(camera.pinhole, camera.cam_from_world[f1]);
    const CorrespondenceResult exact = Correspondence(scene, cam0, cam1);
    double max_stored = 0.0, max_exact = 0.0;
    int compared = 0, validity_mismatch = 0;
    for (int y = 0; y < kSize; ++y) {
      for (int x = 0; x < kSize; ++x) {
        const float d = distance.at<float>(y, x);
        const bool surface = std::isfinite(d) && d < 1e9f;
        const bool valid = sample.flow.valid.at<uint8_t>(y, x) == kValid;
        if (valid != surface) ++validity_mismatch;
        if (!valid) continue;
        const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
        const cv::Vec2d s = stored.at<cv::Vec2d>(y, x);
        max_stored = std::max(
            {max_stored, std::abs(f[0] - s[0]), std::abs(f[1] - s[1])});
        const auto status =
            static_cast<CorrespondenceStatus>(exact.status.at<uint8_t>(y, x));
        if (status == CorrespondenceStatus::kNoDepth ||
            status == CorrespondenceStatus::kBehindTarget) {
          continue;
        }
        const cv::Vec2d e = exact.flow.at<cv::Vec2d>(y, x);
        max_exact =
            std::max({max_exact, std::abs(f[0] - e[0]), std::abs(f[1] - e[1])});
        ++compared;
      }
    }
    EXPECT_EQ(validity_mismatch, 0) << sample.key;
    EXPECT_LE(max_stored, 1e-4) << sample.key;
    EXPECT_LE(max_exact, bound) << sample.key << " step " << step;
    EXPECT_GT(compared, kSize * kSize * 9 / 10) << sample.key;
  }
}

// Posed pairs vs the ray caster's projection of the stored distance
// (<= 1e-4 px), and vs the exact correspondence: float32 distance (relative
// 6e-8) and float32 poses moves p1 by far less than 1e-3 px at these
// parallaxes; validity agrees with the exact visibility except at < 1 % of
// pixels (depth-test threshold at occlusion edges).
TEST_F(Kubric, PosedPairsMatchProjectionOfStoredDistance) {
  const auto source = Open(Root(), {TaskKind::kPosed});
  ASSERT_GE(source->NumSamples(), 4u);
  ASSERT_EQ(source->NumSamples() % 2, 0u);
  const Scene scene = MakeSynthScene(kSeed);
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const Sample sample = source->Convert(i);
    const json& meta = sample.meta;
    EXPECT_EQ(meta["task"], "posed");
    EXPECT_EQ(meta["depth_kind"], "ray_distance");
    const std::string video = sample.key.substr(7, 10);
    const TestCamera camera = ReadCameraIndependently(Root() / video);
    const std::vector<std::string> paths = meta["sources"];
    const int f0 = FrameOf(paths[0]);
    const int f1 = FrameOf(paths[1]);
    const RayCastCamera cam0(camera.pinhole, camera.cam_from_world[f0]);
    const RayCastCamera cam1(camera.pinhole, camera.cam_from_world[f1]);
    const Rigid3d t10 =
        camera.cam_from_world[f1] * camera.cam_from_world[f0].Inverse();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(meta["T_10"][r][c].get<double>(), t10.rotation(r, c), 1e-9);
      }
      EXPECT_NEAR(meta["T_10"][r][3].get<double>(), t10.translation[r], 1e-9);
    }
    cv::Mat distance = ReadTiffIndependently(Root() / paths[2]);
    for (int y = 0; y < kSize; ++y) {
      for (int x = 0; x < kSize; ++x) {
        float& d = distance.at<float>(y, x);
        if (!(d < 1e9f)) d = std::numeric_limits<float>::quiet_NaN();
      }
    }
    const DepthProjectionResult projected =
        ProjectDepthMap(cam0, distance, DepthKind::kRayDistance, cam1);
    const CorrespondenceResult exact = Correspondence(scene, cam0, cam1);
    double max_stored = 0.0, max_exact = 0.0;
    int valid_count = 0, exact_valid_missed = 0, exact_valid = 0;
    for (int y = 0; y < kSize; ++y) {
      for (int x = 0; x < kSize; ++x) {
        const bool valid = sample.flow.valid.at<uint8_t>(y, x) == kValid;
        const bool exact_ok = exact.valid.at<uint8_t>(y, x) == kValid;
        exact_valid += exact_ok;
        if (exact_ok && !valid) ++exact_valid_missed;
        if (!valid) continue;
        ++valid_count;
        ASSERT_EQ(projected.status.at<uint8_t>(y, x),
                  static_cast<uint8_t>(CorrespondenceStatus::kValid));
        const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
        const cv::Vec2d p = projected.flow.at<cv::Vec2d>(y, x);
        max_stored = std::max(
            {max_stored, std::abs(f[0] - p[0]), std::abs(f[1] - p[1])});
        if (exact_ok) {
          const cv::Vec2d e = exact.flow.at<cv::Vec2d>(y, x);
          max_exact = std::max(
              {max_exact, std::abs(f[0] - e[0]), std::abs(f[1] - e[1])});
        }
      }
    }
    EXPECT_GT(valid_count, kSize * kSize / 3) << sample.key;
    EXPECT_LE(max_stored, 1e-4) << sample.key;
    EXPECT_LE(max_exact, 1e-3) << sample.key;
    EXPECT_LE(exact_valid_missed, exact_valid / 100) << sample.key;
  }
}

TEST_F(Kubric, EnumerationKeysTasksAndOptions) {
  const auto all = Open(Root());
  const auto flow = Open(Root(), {TaskKind::kFlow});
  const auto posed = Open(Root(), {TaskKind::kPosed});
  EXPECT_EQ(all->NumSamples(), flow->NumSamples() + posed->NumSamples());
  EXPECT_EQ(flow->NumSamples(), 8u);
  std::vector<std::string> keys;
  for (size_t i = 0; i < 4; ++i) keys.push_back(flow->Describe(i).key);
  EXPECT_EQ(keys[0], "kubric_video_0000_00000_00001");
  EXPECT_EQ(keys[1], "kubric_video_0000_00001_00000");
  EXPECT_EQ(keys[3], "kubric_video_0000_00002_00001");
  const Sample first = flow->Convert(1);
  EXPECT_EQ(first.meta["reverse_key"], "kubric_video_0000_00000_00001");
  EXPECT_EQ(first.meta["direction"], "backward");
  EXPECT_EQ(first.meta["flow_unit_stored"], "pixels");
  EXPECT_EQ(first.meta["camera_model"], "pinhole");
  EXPECT_NEAR(first.meta["K0"][0][0].get<double>(), 35.0 / 32.0 * 512, 1e-9);
  EXPECT_NEAR(first.meta["K0"][0][2].get<double>(), 255.5, 1e-12);
  for (size_t i = 0; i < posed->NumSamples(); ++i) {
    const std::string key = posed->Describe(i).key;
    EXPECT_NE(key.find("_posed_"), std::string::npos) << key;
  }
  // A single video folder as the root.
  const auto one = Open(Root() / "video_0001", {TaskKind::kFlow});
  EXPECT_EQ(one->NumSamples(), 4u);
  EXPECT_EQ(one->Describe(0).key, "kubric_video_0001_00000_00001");
  ReaderOptions limited;
  limited.root = Root();
  limited.tasks = {TaskKind::kFlow};
  limited.limit = 3;
  EXPECT_EQ(KubricReader().Open(limited)->NumSamples(), 3u);
  // Forcing the unit: normalised units scale the pixel video by W and H.
  const auto forced = Open(Root(), {TaskKind::kFlow}, "normalized");
  const Sample pixels = flow->Convert(0);
  const Sample scaled = forced->Convert(0);
  EXPECT_EQ(scaled.meta["flow_unit_source"], "--pass normalized");
  int checked = 0;
  for (int y = 0; y < kSize; y += 37) {
    for (int x = 0; x < kSize; x += 41) {
      const cv::Vec2f p = pixels.flow.flow.at<cv::Vec2f>(y, x);
      const cv::Vec2f s = scaled.flow.flow.at<cv::Vec2f>(y, x);
      if (pixels.flow.valid.at<uint8_t>(y, x) != kValid ||
          scaled.flow.valid.at<uint8_t>(y, x) != kValid) {
        continue;
      }
      EXPECT_NEAR(s[0], 512.0 * p[0], 1e-3 * std::abs(p[0]) + 1e-3);
      ++checked;
    }
  }
  EXPECT_GT(checked, 0);
}

// Ranges between 1 and 4 could be either unit: the reader refuses to guess
// and names the option; --pass pixels converts.
TEST_F(Kubric, AmbiguousFlowUnitNeedsPass) {
  const fs::path root = CopyRoot("ambiguous");
  fs::remove_all(root / "video_0001");
  const json ranges = {{"forward_flow", {{"min", -2.5}, {"max", 2.0}}},
                       {"backward_flow", {{"min", -1.5}, {"max", 1.5}}}};
  std::ofstream(root / "video_0000" / "data_ranges.json") << ranges.dump();
  testing::ExpectPlanningReject([&] { return Open(root, {TaskKind::kFlow}); },
                                "data_ranges.json",
                                "--pass pixels or --pass normalized");
  const auto source = Open(root, {TaskKind::kFlow}, "pixels");
  const Sample sample = source->Convert(0);
  EXPECT_EQ(sample.meta["flow_unit_source"], "--pass pixels");
  const cv::Mat stored =
      DecodeFlowIndependently(root / "video_0000" / "forward_flow_00000.png",
                              ranges["forward_flow"],
                              1.0);
  EXPECT_NEAR(sample.flow.flow.at<cv::Vec2f>(100, 200)[1],
              stored.at<cv::Vec2d>(100, 200)[1],
              1e-5);
  // Posed pairs do not depend on the flow unit.
  EXPECT_GT(Open(root, {TaskKind::kPosed})->NumSamples(), 0u);
}

// Pixels whose depth says "no surface" (Blender's 1e10) are invalid in flow
// samples, and have no depth in posed ones.
TEST_F(Kubric, BackgroundDepthMarksFlowInvalid) {
  const fs::path root = CopyRoot("background");
  const fs::path depth = root / "video_0000" / "depth_00000.tiff";
  cv::Mat distance = ReadTiffIndependently(depth);
  distance(cv::Rect(10, 20, 30, 40)).setTo(1e10f);
  std::vector<uchar> bytes;
  ASSERT_TRUE(cv::imencode(
      ".tiff", distance, bytes, {cv::IMWRITE_TIFF_COMPRESSION, 1}));
  std::ofstream(depth, std::ios::binary)
      .write(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  const Sample sample =
      Open(root / "video_0000", {TaskKind::kFlow})->Convert(0);
  EXPECT_EQ(sample.meta["background_mask"], "depth");
  EXPECT_EQ(cv::countNonZero(sample.flow.valid(cv::Rect(10, 20, 30, 40))), 0);
  EXPECT_EQ(sample.flow.valid.at<uint8_t>(200, 200), kValid);
  // Without depth files the flow stays dense.
  for (int f = 0; f < kFrames; ++f) {
    fs::remove(root / "video_0000" /
               ("depth_0000" + std::to_string(f) + ".tiff"));
  }
  const Sample dense = Open(root / "video_0000", {TaskKind::kFlow})->Convert(0);
  EXPECT_EQ(dense.meta["background_mask"], "none");
  EXPECT_EQ(cv::countNonZero(dense.flow.valid), kSize * kSize);
}

// Renders older than kubric 866c37d record "uv" and "normal" ranges too;
// their flow is Blender's raw format and their depth z: both tasks refuse
// them, naming data_ranges.json and why.
TEST_F(Kubric, LegacyRenderIsRefused) {
  const fs::path root = CopyRoot("legacy");
  fs::remove_all(root / "video_0001");
  json ranges = ReadRanges(root / "video_0000");
  ranges["uv"] = {{"min", 0.0}, {"max", 1.0}};
  ranges["normal"] = {{"min", -1.0}, {"max", 1.0}};
  std::ofstream(root / "video_0000" / "data_ranges.json") << ranges.dump();
  for (const TaskKind task : {TaskKind::kFlow, TaskKind::kPosed}) {
    testing::ExpectPlanningReject([&] { return Open(root, {task}); },
                                  "data_ranges.json",
                                  "raw (-delta_col, delta_row)");
  }
}

// ---- The TFDS form (readers/kubric_tfds.h).

// The suite's raw videos in MOVi's TFDS form (WriteKubricTfds) at `size`.
fs::path TfdsCopy(const fs::path& raw, const std::string& name, int size) {
  const fs::path dir = raw.parent_path() / name / "movi_f" /
                       (std::to_string(size) + "x" + std::to_string(size)) /
                       "1.0.0";
  fs::remove_all(raw.parent_path() / name);
  WriteKubricTfds(raw, dir, size);
  return dir;
}

cv::Mat DecodeRgb(const Bytes& bytes) {
  cv::Mat image = cv::imdecode(bytes, cv::IMREAD_COLOR);
  EXPECT_FALSE(image.empty());
  return image;
}

double MaxFlowDifference(const FlowField& a, const FlowField& b) {
  double largest = 0.0;
  for (int y = 0; y < a.flow.rows; ++y) {
    for (int x = 0; x < a.flow.cols; ++x) {
      const cv::Vec2f d =
          a.flow.at<cv::Vec2f>(y, x) - b.flow.at<cv::Vec2f>(y, x);
      largest =
          std::max({largest, double(std::abs(d[0])), double(std::abs(d[1]))});
    }
  }
  return largest;
}

// The TFDS form of a video and its raw form give the same samples: keys,
// reverse keys, images, flow (the same uint16 codes; only the float32
// rounding of the rescaled range differs: 1e-3 px bounds it, against a
// quantisation step of (max - min) / 65535 ~ 1e-3 .. 1e-2 px), validity
// and intrinsics; posed pairs agree up to the 16-bit re-quantisation of the
// distance (step (max - min) / 65535 of the video's range).
TEST_F(Kubric, TfdsFormMatchesRawForm) {
  const fs::path dir = TfdsCopy(Root(), "tfds512", kSize);
  const auto raw = Open(Root());
  const auto tfds = Open(dir.parent_path().parent_path().parent_path());
  std::map<std::string, size_t> raw_index;
  for (size_t i = 0; i < raw->NumSamples(); ++i) {
    raw_index[raw->Describe(i).key] = i;
  }
  ASSERT_EQ(tfds->NumSamples(), raw->NumSamples());
  size_t flow_samples = 0, posed_samples = 0;
  for (size_t i = 0; i < tfds->NumSamples(); ++i) {
    const PlannedSample planned = tfds->Describe(i);
    ASSERT_EQ(raw_index.count(planned.key), 1u) << planned.key;
    const Sample a = raw->Convert(raw_index[planned.key]);
    const Sample b = tfds->Convert(i);
    EXPECT_EQ(a.meta["reverse_key"], b.meta["reverse_key"]) << planned.key;
    EXPECT_EQ(b.meta["split"], "train");
    EXPECT_EQ(a.meta["K0"], b.meta["K0"]);
    cv::Mat rgb_a = DecodeRgb(a.image0), rgb_b = DecodeRgb(b.image0);
    EXPECT_EQ(cv::norm(rgb_a, rgb_b, cv::NORM_INF), 0.0) << planned.key;
    if (planned.task == TaskKind::kFlow) {
      ++flow_samples;
      EXPECT_LT(MaxFlowDifference(a.flow, b.flow), 1e-3) << planned.key;
      EXPECT_EQ(cv::norm(a.flow.valid, b.flow.valid, cv::NORM_INF), 0.0);
      EXPECT_EQ(b.meta["flow_unit_stored"], "pixels");
    } else {
      ++posed_samples;
      cv::Mat differ;
      cv::compare(a.flow.valid, b.flow.valid, differ, cv::CMP_NE);
      EXPECT_LT(cv::countNonZero(differ), kSize * kSize / 1000) << planned.key;
      cv::Mat both;
      cv::bitwise_and(a.flow.valid, b.flow.valid, both);
      double largest = 0.0;
      for (int y = 0; y < kSize; ++y) {
        for (int x = 0; x < kSize; ++x) {
          if (!both.at<uint8_t>(y, x)) continue;
          const cv::Vec2f d =
              a.flow.flow.at<cv::Vec2f>(y, x) - b.flow.flow.at<cv::Vec2f>(y, x);
          largest = std::max(
              {largest, double(std::abs(d[0])), double(std::abs(d[1]))});
        }
      }
      EXPECT_LT(largest, 0.05) << planned.key;
    }
  }
  EXPECT_GT(flow_samples, 0u);
  EXPECT_GT(posed_samples, 0u);
}

// At the 256 x 256 config the flow is the raw flow of source pixel
// (2x, 2y) halved (the top-left sample of each block, 0.25 px up-left of the
// pixel centre), and the intrinsics are those of 256 px.
TEST_F(Kubric, TfdsDownscaledConfigSamplesTheBlockCorner) {
  const fs::path dir = TfdsCopy(Root(), "tfds256", kSize / 2);
  const auto raw = Open(Root(), {TaskKind::kFlow});
  const auto tfds = Open(dir, {TaskKind::kFlow});
  const Sample a = raw->Convert(0);
  const Sample b = tfds->Convert(0);
  ASSERT_EQ(raw->Describe(0).key, tfds->Describe(0).key);
  EXPECT_EQ(b.meta["gt_subsample"]["step"], 2);
  EXPECT_DOUBLE_EQ(b.meta["gt_subsample"]["offset_px"].get<double>(), -0.25);
  EXPECT_DOUBLE_EQ(b.meta["K0"][0][0].get<double>(), 280.0);
  ASSERT_EQ(b.flow.flow.cols, kSize / 2);
  double largest = 0.0;
  int valid = 0;
  for (int y = 0; y < kSize / 2; ++y) {
    for (int x = 0; x < kSize / 2; ++x) {
      if (!b.flow.valid.at<uint8_t>(y, x)) continue;
      ++valid;
      const cv::Vec2f d = 0.5f * a.flow.flow.at<cv::Vec2f>(2 * y, 2 * x) -
                          b.flow.flow.at<cv::Vec2f>(y, x);
      largest =
          std::max({largest, double(std::abs(d[0])), double(std::abs(d[1]))});
    }
  }
  EXPECT_LT(largest, 1e-3);
  EXPECT_EQ(valid + b.meta["subsample_invalidated"].get<int>(),
            kSize * kSize / 4);
  EXPECT_GT(valid, kSize * kSize / 4 * 9 / 10);
}

// A flipped data byte fails the record's CRC (the samples reading it are
// FileErrors naming shard and record); a flipped length header makes the
// shard one planning reject; several configs under the root are refused.
TEST_F(Kubric, TfdsCorruptRecordsNameShardAndRecord) {
  const fs::path dir = TfdsCopy(Root(), "tfds_bad", kSize);
  const fs::path shard = dir / "movi_f-train.tfrecord-00001-of-00002";
  {
    std::fstream f(shard, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(fs::file_size(shard) / 2));
    char c = 0;
    f.read(&c, 1);
    f.seekp(static_cast<std::streamoff>(fs::file_size(shard) / 2));
    c ^= 0x10;
    f.write(&c, 1);
  }
  const auto source = Open(dir, {TaskKind::kFlow});
  size_t failed = 0;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    if (source->Describe(i).group != "video_0001") continue;
    ExpectFileError([&] { source->Convert(i); },
                    "movi_f-train.tfrecord-00001-of-00002",
                    "record 0 (at byte 0): data CRC mismatch");
    ++failed;
  }
  EXPECT_GT(failed, 0u);
  EXPECT_NO_THROW(source->Convert(0));  // video_0000 lives in shard 0

  {
    std::fstream f(shard, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(2);
    f.put('\x7f');
  }
  testing::ExpectPlanningReject([&] { return Open(dir, {TaskKind::kFlow}); },
                                "movi_f-train.tfrecord-00001-of-00002",
                                "record 0 (at byte 0): length CRC mismatch");

  TfdsCopy(Root(), "tfds_two", kSize / 2);
  WriteKubricTfds(
      Root(), Root().parent_path() / "tfds_two/movi_f/512x512/1.0.0", kSize);
  ExpectFileError([&] { Open(Root().parent_path() / "tfds_two"); },
                  "tfds_two",
                  "several TFDS data folders");
}

// Rewrites every record of `shard` through `edit` (a decode and re-encode).
void RewriteRecords(const fs::path& shard,
                    const std::function<void(TfExampleWriter&)>& edit) {
  const Bytes file = ReadFileBytes(shard);
  Bytes out;
  for (const TfRecordEntry& entry : IndexTfRecords(file, shard)) {
    const TfExample example =
        DecodeTfExample(TfRecordData(file, shard, entry), shard);
    TfExampleWriter writer;
    for (const auto& [key, f] : example) {
      if (f.kind == TfFeatureKind::kBytes) {
        for (const ByteSpan b : f.bytes) {
          writer.bytes[key].emplace_back(b.begin(), b.end());
        }
      } else if (f.kind == TfFeatureKind::kFloat) {
        writer.floats[key] = FloatValues(f, shard, key);
      } else {
        writer.int64s[key] = Int64Values(f, 0, f.count, shard, key);
      }
    }
    edit(writer);
    AppendTfRecord(out, writer.Encode());
  }
  WriteFileBytes(shard, out);
}

// features.json in TFDS's older {"type", "content"} layout.
json LegacyFeature(const json& node) {
  const std::string cls = node["pythonClassName"];
  json content = json::object();
  if (node.contains("featuresDict")) {
    for (const auto& [name, child] : node["featuresDict"]["features"].items()) {
      content[name] = LegacyFeature(child);
    }
  } else if (node.contains("sequence")) {
    content = {
        {"feature", LegacyFeature(node["sequence"]["feature"])},
        {"length", std::stoi(node["sequence"]["length"].get<std::string>())}};
  } else {
    for (const char* body : {"tensor", "image", "video"}) {
      if (!node.contains(body)) continue;
      const json& b = node[body];
      json shape = json::array();
      for (const json& d : b["shape"]["dimensions"]) {
        shape.push_back(std::stoi(d.get<std::string>()));
      }
      content = {{"shape", shape}, {"dtype", b["dtype"]}};
      if (b.contains("encoding")) content["encoding"] = b["encoding"];
      if (b.contains("encodingFormat"))
        content["encoding_format"] = b["encodingFormat"];
    }
  }
  return {{"type", cls}, {"content", content}};
}

// The older features.json layout reads the same; values the builders never
// store are refused naming the record: a flow range of thousands of image
// sizes (not pixels) and a flow code beyond uint16.
TEST_F(Kubric, TfdsLegacySpecAndImplausibleValues) {
  const fs::path dir = TfdsCopy(Root(), "tfds_legacy", kSize);
  const Sample before = Open(dir, {TaskKind::kFlow})->Convert(0);
  std::ifstream in(dir / "features.json");
  const json legacy = LegacyFeature(json::parse(in));
  std::ofstream(dir / "features.json") << legacy.dump(2);
  const auto source = Open(dir, {TaskKind::kFlow});
  EXPECT_EQ(MaxFlowDifference(before.flow, source->Convert(0).flow), 0.0);

  const fs::path shard = dir / "movi_f-train.tfrecord-00000-of-00002";
  RewriteRecords(shard, [](TfExampleWriter& w) {
    for (float& v : w.floats["metadata/forward_flow_range"]) v *= 4096.0f;
    w.int64s["backward_flow"][2 * kSize * kSize + 7] = 70000;  // frame 1
  });
  const auto bad = Open(dir, {TaskKind::kFlow});
  ASSERT_EQ(bad->Describe(0).key, "kubric_video_0000_00000_00001");
  ExpectFileError([&] { bad->Convert(0); },
                  "movi_f-train.tfrecord-00000-of-00002 record 0",
                  "not a pixel range");
  ExpectFileError([&] { bad->Convert(1); },
                  "movi_f-train.tfrecord-00000-of-00002 record 0",
                  "70000, not a uint16 code");
}

TEST_F(Kubric, BadInputNamesTheFile) {
  testing::ExpectEmptyRootFileError(KubricReader(), "no Kubric video folder");

  const fs::path root = CopyRoot("bad");
  fs::remove_all(root / "video_0001");
  const fs::path video = root / "video_0000";
  auto truncate = [](const fs::path& path) {
    fs::resize_file(path, fs::file_size(path) / 2);
  };
  truncate(video / "forward_flow_00000.png");
  truncate(video / "depth_00001.tiff");
  const auto source = Open(root, {TaskKind::kFlow});
  ExpectFileError([&] { source->Convert(0); }, "forward_flow_00000.png", "");
  // Sample 1 is 00001 -> 00000, whose validity reads depth_00001.tiff.
  ExpectFileError([&] { source->Convert(1); }, "depth_00001.tiff", "truncated");

  std::ofstream(video / "data_ranges.json")
      << "{\"forward_flow\": {\"min\": 1}}";
  testing::ExpectPlanningReject(
      [&] { return Open(root, {TaskKind::kFlow}); }, "data_ranges.json", "");

  std::ofstream(video / "metadata.json") << "{\"flags\": {}}";
  testing::ExpectPlanningReject([&] { return Open(root, {TaskKind::kPosed}); },
                                "metadata.json",
                                "camera");
}

}  // namespace
}  // namespace panconvert
