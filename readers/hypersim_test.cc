#include "readers/hypersim.h"

#include "core/depth_flow.h"
#include "formats/half.h"
#include "formats/hdf5_dataset.h"
#include "formats/test_util.h"
#include "readers/reader_test_util.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using testing::ExpectFileError;
using testing::TestDir;

constexpr uint64_t kSeed = 5;
// Unit roundoff of IEEE binary16 (11 significant bits): a stored distance r
// is within r * 2^-11 of the true one.
constexpr double kHalfRoundoff = 1.0 / 2048.0;

// The generator's cameras and motion (hypersim.cc), restated: scene s (from
// 0) has M_cam_from_uv = diag(tan 30, 0.75 tan 30, -1), tilt-shifted for even
// s; trajectory SynthTrajectory(seed, s, frames) with step 0.25, 2.5 degrees.
Matrix3d CamFromUv(int scene_index) {
  const double t = std::tan(M_PI / 6.0);
  Matrix3d m = Vector3d(t, 0.75 * t, -1.0).asDiagonal();
  if (scene_index % 2 == 0) {
    m(0, 2) = -0.06;
    m(1, 2) = 0.09;
    m(2, 1) = 0.004;
    m(2, 2) = -1.004;
  }
  return m;
}

SynthTrajectoryOptions Motion() {
  SynthTrajectoryOptions motion;
  motion.step = 0.25;
  motion.turn_degrees = 2.5;
  return motion;
}

// Two scenes (ai_001_001 tilt-shift, split train; ai_001_002 standard, split
// val) of three frames, rendered once per test binary (1024x768 ray casting
// takes seconds); each test works on its own copy.
fs::path SynthRoot() {
  return testing::CopyOfSynthTree(HypersimReader(),
                                  testing::TestDir() / HypersimReader().name(),
                                  kSeed,
                                  /*frames=*/3,
                                  /*sequences=*/2);
}

// Each test's folder (its copy of the tree) is removed afterwards.
using Hypersim = testing::TestRemovingItsDir;

std::string ReadFileText(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  return std::string(bytes.begin(), bytes.end());
}

void ExpectConvertFileError(const SampleSource& source,
                            size_t index,
                            const std::string& name,
                            const std::string& reason) {
  ExpectFileError([&] { source.Convert(index); }, name, reason);
}

std::unique_ptr<SampleSource> Open(const fs::path& root,
                                   const std::string& split = "",
                                   const std::string& camera = "") {
  return testing::OpenReader(
      HypersimReader(), root, testing::Choices{}.Split(split).Camera(camera));
}

// Opens with declared options, as --NAME or a recipe's "options" give them.
std::unique_ptr<SampleSource> OpenDeclared(ReaderOptions options,
                                           nlohmann::json declared) {
  options.declared = std::move(declared);
  return HypersimReader().Open(options);
}

// Writes `pairs` to `file` as `panconvert pairs hypersim` does and opens
// with it as the pairs_file.
std::unique_ptr<SampleSource> OpenPairs(
    const ReaderOptions& options,
    const fs::path& file,
    const std::vector<HypersimPair>& pairs) {
  std::string text;
  for (const HypersimPair& pair : pairs) {
    text += HypersimPairJson(pair).dump() + "\n";
  }
  WriteFileBytes(file, AsBytes(text));
  return OpenDeclared(options, {{"pairs_file", file.string()}});
}

// Half-precision storage of a distance map, as written (NaN: no hit).
cv::Mat StoredDistance(const cv::Mat& distance64) {
  cv::Mat stored(distance64.size(), CV_32FC1);
  for (int y = 0; y < distance64.rows; ++y) {
    for (int x = 0; x < distance64.cols; ++x) {
      const double d = distance64.at<double>(y, x);
      stored.at<float>(y, x) =
          std::isfinite(d) ? HalfToFloat(FloatToHalf(static_cast<float>(d)))
                           : std::numeric_limits<float>::quiet_NaN();
    }
  }
  return stored;
}

bool SameBits(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return false;
  for (int y = 0; y < a.rows; ++y) {
    for (int x = 0; x < a.cols; ++x) {
      const float p = a.at<float>(y, x), q = b.at<float>(y, x);
      if (!(p == q || (std::isnan(p) && std::isnan(q)))) return false;
    }
  }
  return true;
}

// Converted flow against (a) the flow ray-cast from the stored float16
// distance (ProjectDepthMap, kRayDistance: the ray caster's own Hypersim ray
// model) and (b) the exact geometry (Correspondence), within the float16
// bound propagated per pixel: the flow moved by r -> r (1 +- 2^-11).
TEST_F(Hypersim, SynthConvertsToTheStoredAndTheExactFlow) {
  const fs::path root = SynthRoot();
  const auto source = Open(root);
  ASSERT_GT(source->NumSamples(), 0u);
  const Scene scene = MakeSynthScene(kSeed);
  int checked_scenes[2] = {0, 0};
  double worst_stored = 0.0, largest_bound = 0.0, worst_exact = 0.0;
  double worst_excess = -std::numeric_limits<double>::infinity();
  double lowest_agreement = 1.0, largest_flow = 0.0;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    const Sample sample = source->Convert(i);
    const int s = sample.meta["scene"] == "ai_001_001" ? 0 : 1;
    // Two samples (one pair, both directions) per scene keep the test short.
    if (checked_scenes[s] >= 2) continue;
    ++checked_scenes[s];
    const int frame0 = sample.meta["frame0"];
    const int frame1 = sample.meta["frame1"];
    EXPECT_EQ(sample.meta["tilt_shift"], s == 0);
    EXPECT_EQ(sample.meta["camera_model"], "hypersim_projective");
    EXPECT_EQ(sample.meta["split"], s == 0 ? "train" : "val");
    EXPECT_EQ(sample.image0_ext, "jpg");
    EXPECT_EQ(
        sample.image0,
        ReadFileBytes(root / sample.meta["scene"].get<std::string>() /
                      "images/scene_cam_00_final_preview" /
                      ("frame.000" + std::to_string(frame0) + ".tonemap.jpg")))
        << "tonemap JPEG bytes kept as shipped";

    const HypersimCamera model{1024, 768, CamFromUv(s)};
    const std::vector<Rigid3d> poses = SynthTrajectory(kSeed, s, 3, Motion());
    const RayCastCamera camera0(model, poses[frame0]);
    const RayCastCamera camera1(model, poses[frame1]);
    const RenderResult render0 = Render(scene, camera0, {false});
    const cv::Mat stored = StoredDistance(render0.distance64);
    EXPECT_TRUE(SameBits(
        stored,
        ReadHypersimDepth(
            root / sample.meta["scene"].get<std::string>() /
            "images/scene_cam_00_geometry_hdf5" /
            ("frame.000" + std::to_string(frame0) + ".depth_meters.hdf5"))))
        << "the file holds the float16 distance";
    const DepthProjectionResult from_stored =
        ProjectDepthMap(camera0, stored, DepthKind::kRayDistance, camera1);
    cv::Mat up = stored * (1.0 + kHalfRoundoff);
    cv::Mat down = stored * (1.0 - kHalfRoundoff);
    const DepthProjectionResult high =
        ProjectDepthMap(camera0, up, DepthKind::kRayDistance, camera1);
    const DepthProjectionResult low =
        ProjectDepthMap(camera0, down, DepthKind::kRayDistance, camera1);
    const CorrespondenceResult exact = Correspondence(scene, camera0, camera1);

    int agree = 0, valid_both = 0, valid_not_projected = 0;
    double max_stored = 0.0, max_bound = 0.0;
    double max_excess = -std::numeric_limits<double>::infinity();
    for (int y = 0; y < 768; ++y) {
      for (int x = 0; x < 1024; ++x) {
        const bool ours = sample.flow.valid.at<uint8_t>(y, x) == kValid;
        const bool truth = exact.valid.at<uint8_t>(y, x) == kValid;
        agree += ours == truth ? 1 : 0;
        if (!ours) continue;
        const auto status = static_cast<CorrespondenceStatus>(
            from_stored.status.at<uint8_t>(y, x));
        if (status != CorrespondenceStatus::kValid) {
          ++valid_not_projected;
          continue;
        }
        const cv::Vec2f f = sample.flow.flow.at<cv::Vec2f>(y, x);
        const cv::Vec2d g = from_stored.flow.at<cv::Vec2d>(y, x);
        max_stored = std::max(
            {max_stored, std::abs(f[0] - g[0]), std::abs(f[1] - g[1])});
        if (!truth) continue;
        ++valid_both;
        const cv::Vec2d e = exact.flow.at<cv::Vec2d>(y, x);
        const cv::Vec2d h = high.flow.at<cv::Vec2d>(y, x);
        const cv::Vec2d l = low.flow.at<cv::Vec2d>(y, x);
        // Linear in r over the interval: the larger end moves the most.
        const double bound = std::max(cv::norm(h - g), cv::norm(l - g));
        max_bound = std::max(max_bound, bound);
        largest_flow = std::max(largest_flow, cv::norm(e));
        const double error_exact = cv::norm(cv::Vec2d(f[0], f[1]) - e);
        worst_exact = std::max(worst_exact, error_exact);
        max_excess = std::max(max_excess, error_exact - bound);
      }
    }
    const double agreement = double(agree) / (1024.0 * 768.0);
    EXPECT_EQ(valid_not_projected, 0);
    EXPECT_GT(valid_both, 1024 * 768 / 3);
    EXPECT_LE(max_stored, 1e-4) << sample.key << ": against the stored depth";
    // Against the exact geometry: within the propagated float16 bound (plus
    // the float32 rounding of the flow, 1e-4 px).
    EXPECT_LE(max_excess, 1e-4) << sample.key << ": bound " << max_bound;
    EXPECT_GE(agreement, 0.995) << sample.key << ": validity vs Correspondence";
    worst_stored = std::max(worst_stored, max_stored);
    worst_excess = std::max(worst_excess, max_excess);
    largest_bound = std::max(largest_bound, max_bound);
    lowest_agreement = std::min(lowest_agreement, agreement);
  }
  EXPECT_EQ(checked_scenes[0], 2) << "a tilt-shift pair was converted";
  EXPECT_EQ(checked_scenes[1], 2) << "a standard pair was converted";
  EXPECT_GT(largest_flow, 50.0) << "the pairs should move noticeably";
  std::printf(
      "hypersim synth: max |flow - stored-depth GT| %.3g px; max |flow - "
      "exact| %.3g px, max (error - float16 bound) %.3g px (largest bound "
      "%.3g px, largest flow %.1f px); validity agreement >= %.4f\n",
      worst_stored,
      worst_exact,
      worst_excess,
      largest_bound,
      largest_flow,
      lowest_agreement);
}

// Ray-cast covisibility of a pair (min of both directions): the fraction of
// img0 pixels with geometry that Correspondence marks valid.
double TrueCovisibility(const Scene& scene,
                        const RayCastCamera& a,
                        const RayCastCamera& b) {
  auto fraction = [&](const RayCastCamera& c0, const RayCastCamera& c1) {
    const CorrespondenceResult match = Correspondence(scene, c0, c1);
    int with_geometry = 0, valid = 0;
    for (int y = 0; y < c0.height(); ++y) {
      for (int x = 0; x < c0.width(); ++x) {
        const auto status =
            static_cast<CorrespondenceStatus>(match.status.at<uint8_t>(y, x));
        if (status == CorrespondenceStatus::kNoDepth) continue;
        ++with_geometry;
        valid += status == CorrespondenceStatus::kValid ? 1 : 0;
      }
    }
    return with_geometry == 0 ? 0.0 : double(valid) / with_geometry;
  };
  return std::min(fraction(a, b), fraction(b, a));
}

TEST_F(Hypersim, PairSelectionKeepsTheTrulyCovisiblePairs) {
  // A 12-frame trajectory of the tilt-shift camera at 256x192 (the same M,
  // fewer pixels, to keep ray casting short), scored from float16 distance
  // sampled every 4 pixels.
  const Scene scene = MakeSynthScene(kSeed);
  const HypersimCamera model{256, 192, CamFromUv(0)};
  const int frames = 12;
  const std::vector<Rigid3d> poses =
      SynthTrajectory(kSeed, 0, frames, Motion());
  std::vector<RayCastCamera> cameras;
  for (const Rigid3d& pose : poses) cameras.emplace_back(model, pose);
  PairSelectionOptions options;
  options.sample_stride = 4;
  options.pairs_per_frame = 100;  // the cap is tested in core
  // A narrower range than the default [0.4, 0.95], so that this trajectory
  // has pairs on both sides of it.
  options.min_covisibility = 0.55;
  options.max_covisibility = 0.85;
  auto load = [&](int k) {
    PosedView view;
    view.camera = model;
    view.cam_from_world = poses[k];
    view.depth = StoredDistance(Render(scene, cameras[k], {false}).distance64);
    view.kind = DepthKind::kRayDistance;
    return view;
  };
  const std::vector<ScoredPair> scored = ScorePosedPairs(frames, load, options);
  ASSERT_EQ(scored.size(), 65u)
      << "window 10 over 12 frames: 10 + 10 + 9 + ... + 1";
  int in_range = 0, out_of_range = 0;
  double max_error = 0.0;
  for (const ScoredPair& pair : scored) {
    const double truth =
        TrueCovisibility(scene, cameras[pair.frame0], cameras[pair.frame1]);
    max_error = std::max(max_error, std::abs(truth - pair.covisibility));
    // Decisions are checked away from the range ends by the score's error
    // (margin 0.04: the sampled score runs 0.01 to 0.03 above the ray-cast
    // value, as the coarse depth test lets some occluded samples through).
    if (truth >= options.min_covisibility + 0.04 &&
        truth <= options.max_covisibility - 0.04) {
      ++in_range;
      EXPECT_TRUE(pair.selected) << pair.frame0 << "-" << pair.frame1
                                 << " true covisibility " << truth;
    } else if (truth < options.min_covisibility - 0.04 ||
               truth > options.max_covisibility + 0.04) {
      ++out_of_range;
      EXPECT_FALSE(pair.selected) << pair.frame0 << "-" << pair.frame1
                                  << " true covisibility " << truth;
    }
  }
  EXPECT_LE(max_error, 0.04) << "sampled score vs ray-cast covisibility";
  EXPECT_GT(in_range, 5);
  EXPECT_GT(out_of_range, 5);
  std::printf(
      "pair selection: %zu candidates, %d truly in range, %d out; max "
      "|score - true covisibility| %.4f\n",
      scored.size(),
      in_range,
      out_of_range,
      max_error);
}

TEST_F(Hypersim, EnumeratesPairsBothDirectionsSplitsCamerasAndExclusions) {
  const fs::path root = SynthRoot();
  const auto all = Open(root);
  const std::vector<std::string> keys = testing::KeysOf(*all);
  // Three frames per trajectory: candidates 0-1, 0-2, 1-2, each in range.
  const std::vector<std::string> expected = {
      "hypersim_ai_001_001_cam_00_0000_0001",
      "hypersim_ai_001_001_cam_00_0001_0000",
      "hypersim_ai_001_001_cam_00_0000_0002",
      "hypersim_ai_001_001_cam_00_0002_0000",
      "hypersim_ai_001_001_cam_00_0001_0002",
      "hypersim_ai_001_001_cam_00_0002_0001",
      "hypersim_ai_001_002_cam_00_0000_0001",
      "hypersim_ai_001_002_cam_00_0001_0000",
      "hypersim_ai_001_002_cam_00_0000_0002",
      "hypersim_ai_001_002_cam_00_0002_0000",
      "hypersim_ai_001_002_cam_00_0001_0002",
      "hypersim_ai_001_002_cam_00_0002_0001"};
  EXPECT_EQ(keys, expected);
  const PlannedSample planned = all->Describe(1);
  EXPECT_EQ(planned.task, TaskKind::kPosed);
  EXPECT_EQ(planned.group, "train");
  ASSERT_EQ(planned.source_paths.size(), 7u);
  EXPECT_EQ(
      planned.source_paths[0],
      "ai_001_001/images/scene_cam_00_final_preview/frame.0001.tonemap.jpg");
  EXPECT_EQ(planned.source_paths[3],
            "ai_001_001/images/scene_cam_00_geometry_hdf5/"
            "frame.0000.depth_meters.hdf5");
  const Sample backward = all->Convert(1);
  EXPECT_EQ(backward.meta["reverse_key"], keys[0]);
  EXPECT_EQ(backward.meta["direction"], "backward");
  EXPECT_EQ(backward.meta["depth_unit"], "m");
  EXPECT_EQ(backward.meta["task"], "posed");
  EXPECT_GT(backward.meta["covisibility"].get<double>(), 0.4);
  // T_10 is cam1_from_cam0 in metres: the synthetic camera centres.
  const std::vector<Rigid3d> poses = SynthTrajectory(kSeed, 0, 3, Motion());
  const Matrix4d t10 = RelativePose(poses[0], poses[1]).ToMatrix();
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      EXPECT_NEAR(backward.meta["T_10"][r][c].get<double>(), t10(r, c), 1e-12);
    }
  }
  // The standard scene carries K (fx = 512 / tan 30 = 886.81, centred).
  const Sample standard = all->Convert(6);
  ASSERT_TRUE(standard.meta.contains("K0"));
  EXPECT_NEAR(
      standard.meta["K0"][0][0].get<double>(), 512 / std::tan(M_PI / 6), 1e-9);
  EXPECT_NEAR(standard.meta["K0"][0][2].get<double>(), 511.5, 1e-9);
  EXPECT_NEAR(standard.meta["K0"][1][2].get<double>(), 383.5, 1e-9);
  EXPECT_FALSE(backward.meta.contains("K0")) << "tilt-shift: no K";

  EXPECT_EQ(Open(root, "val")->NumSamples(), 6u);
  EXPECT_EQ(Open(root, "val")->Describe(0).key, expected[6]);
  // No sample: the framework's empty-enumeration error names the root.
  ExpectFileError([&] { Open(root, "test"); },
                  root.filename().string(),
                  "holds no Hypersim sample");
  EXPECT_EQ(Open(root, "", "cam_00")->NumSamples(), 12u);
  ExpectFileError([&] { Open(root, "", "cam_01"); },
                  root.filename().string(),
                  "holds no Hypersim sample");
  ReaderOptions options;
  options.root = root;
  options.tasks = {TaskKind::kPosed};
  options.limit = 3;
  EXPECT_EQ(HypersimReader().Open(options)->NumSamples(), 3u);

  // Selection options: a window of 1 keeps consecutive frames only; a range
  // that no pair reaches keeps nothing.
  options.limit = 0;
  EXPECT_EQ(OpenDeclared(options, {{"window", 1}})->NumSamples(), 8u);
  ExpectFileError(
      [&] {
        OpenDeclared(options,
                     {{"min_covisibility", 0.99}, {"max_covisibility", 1.0}});
      },
      root.filename().string(),
      "holds no Hypersim sample");

  // The official split file excludes frame 1 of ai_001_001.
  const fs::path split = root / "metadata_images_split_scene_v1.csv";
  std::string text = ReadFileText(split);
  const std::string row = "ai_001_001,cam_00,1,True,,train";
  ASSERT_NE(text.find(row), std::string::npos);
  text.replace(text.find(row),
               row.size(),
               "ai_001_001,cam_00,1,False,\"rendering artefacts, test\",");
  WriteFileBytes(split, AsBytes(text));
  const std::vector<std::string> excluded =
      testing::KeysOf(*Open(root, "train"));
  EXPECT_EQ(excluded,
            (std::vector<std::string>{"hypersim_ai_001_001_cam_00_0000_0002",
                                      "hypersim_ai_001_001_cam_00_0002_0000"}));
  // Frames the split file does not list are not enumerated either.
  text.erase(text.find("ai_001_002,cam_00,2"));
  WriteFileBytes(split, AsBytes(text));
  EXPECT_EQ(Open(root, "val")->NumSamples(), 2u);
  // A bad partition name is the file's error.
  WriteFileBytes(split, AsBytes(text + "ai_001_002,cam_00,2,True,,holdout\n"));
  ExpectFileError(
      [&] { Open(root); }, "metadata_images_split_scene_v1.csv", "holdout");

  // Without the split file: every frame, split "unsplit"; --split fails.
  fs::remove(split);
  const auto unsplit = Open(root);
  EXPECT_EQ(unsplit->NumSamples(), 12u);
  EXPECT_EQ(unsplit->Describe(0).group, "unsplit");
  EXPECT_EQ(unsplit->ByteOptions()["split_file"], "none");
  ExpectFileError([&] { Open(root, "train"); },
                  "metadata_images_split_scene_v1.csv",
                  "needs the official split file");
}

TEST_F(Hypersim, PairsFileRoundTrip) {
  const fs::path root = SynthRoot();
  ReaderOptions options;
  options.root = root;
  std::ostringstream lines;
  EXPECT_EQ(WriteHypersimPairs(options, {}, lines), 6u);
  const std::string text = lines.str();
  const nlohmann::json first =
      nlohmann::json::parse(text.substr(0, text.find('\n')));
  EXPECT_EQ(first["scene"], "ai_001_001");
  EXPECT_EQ(first["frame0"], 0);
  EXPECT_EQ(first["frame1"], 1);
  EXPECT_GE(first["covisibility"].get<double>(), 0.4);
  EXPECT_LE(first["covisibility"].get<double>(), 0.95);
  EXPECT_NEAR(first["baseline_m"].get<double>(),
              RelativePose(SynthTrajectory(kSeed, 0, 3, Motion())[1],
                           SynthTrajectory(kSeed, 0, 3, Motion())[0])
                  .translation.norm(),
              1e-9);

  const fs::path file = root.parent_path() / "pairs.jsonl";
  WriteFileBytes(file, AsBytes(text));
  const std::vector<HypersimPair> pairs = ReadHypersimPairs(file);
  ASSERT_EQ(pairs.size(), 6u);
  EXPECT_EQ(
      testing::KeysOf(*OpenDeclared(options, {{"pairs_file", file.string()}})),
      testing::KeysOf(*Open(root)));
  // Only one pair from the file: its two directions.
  const fs::path listed = root.parent_path() / "listed.jsonl";
  const auto one = OpenPairs(options, listed, {pairs[4]});
  EXPECT_EQ(testing::KeysOf(*one),
            (std::vector<std::string>{"hypersim_ai_001_002_cam_00_0000_0002",
                                      "hypersim_ai_001_002_cam_00_0002_0000"}));
  // An empty list converts nothing (it does not fall back to selection):
  // the framework's empty-enumeration error.
  EXPECT_THROW(OpenPairs(options, listed, {}), FileError);
  // A pair naming a frame that is not enumerated is refused.
  HypersimPair missing = pairs[0];
  missing.frame1 = 7;
  EXPECT_THROW(OpenPairs(options, listed, {missing}), std::invalid_argument);
  WriteFileBytes(file, AsBytes(text + "{\"scene\": \"ai_001_001\"}\n"));
  ExpectFileError([&] { ReadHypersimPairs(file); }, "pairs.jsonl", "line 7");
  WriteFileBytes(file, AsBytes("not json\n"));
  ExpectFileError([&] { ReadHypersimPairs(file); }, "pairs.jsonl", "line 1");
}

// Pair selection reads every depth map (hours on the real dataset): it
// reports each view and stops when asked, before anything is converted.
TEST_F(Hypersim, PlanningReportsViewsAndStopsWhenAsked) {
  ReaderOptions options;
  options.root = SynthRoot();
  std::vector<ProgressUpdate> seen;
  options.planning_progress = [&seen](const ProgressUpdate& update) {
    seen.push_back(update);
    return true;
  };
  const size_t samples = HypersimReader().Open(options)->NumSamples();
  EXPECT_GT(samples, 0u);
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.front().done, 0u);
  EXPECT_EQ(seen.back().done, seen.back().total);
  EXPECT_GT(seen.back().total, 0u);
  options.planning_progress = [](const ProgressUpdate& update) {
    return update.done < 1;
  };
  EXPECT_THROW(HypersimReader().Open(options), ProgressCancelled);
  // A pairs file needs no selection: nothing to report.
  seen.clear();
  options.planning_progress = [&seen](const ProgressUpdate& update) {
    seen.push_back(update);
    return true;
  };
  HypersimPair pair;
  pair.scene = "ai_001_001";
  pair.camera = "cam_00";
  pair.frame0 = 0;
  pair.frame1 = 1;
  EXPECT_EQ(OpenPairs(options, options.root.parent_path() / "one.jsonl", {pair})
                ->NumSamples(),
            2u);
  EXPECT_TRUE(seen.empty());
}

TEST_F(Hypersim, BadInputNamesTheFile) {
  testing::ExpectEmptyRootFileError(HypersimReader(), "ai_VVV_NNN");

  fs::path root = SynthRoot();
  fs::remove(root / "metadata_camera_parameters.csv");
  ExpectFileError(
      [&] { Open(root); }, "metadata_camera_parameters.csv", "not found");

  root = SynthRoot();
  {
    const fs::path csv = root / "metadata_camera_parameters.csv";
    std::string text = ReadFileText(csv);
    text.erase(text.find("ai_001_002"));
    WriteFileBytes(csv, AsBytes(text));
    testing::ExpectPlanningReject([&] { return Open(root); },
                                  "metadata_camera_parameters.csv",
                                  "no row for scene ai_001_002");
  }

  root = SynthRoot();
  fs::remove(root / "ai_001_002/_detail/metadata_scene.csv");
  testing::ExpectPlanningReject(
      [&] { return Open(root); }, "ai_001_002/_detail/metadata_scene.csv", "");

  root = SynthRoot();
  {
    // Positions with fewer rows than frames.
    const fs::path positions =
        root / "ai_001_001/_detail/cam_00/camera_keyframe_positions.hdf5";
    Array array = ReadHdf5Dataset(positions, "dataset");
    array.shape[0] = 2;
    array.data.resize(2 * 3 * 8);
    WriteHdf5Dataset(positions, "dataset", array);
    testing::ExpectPlanningReject([&] { return Open(root); },
                                  "camera_keyframe_positions.hdf5",
                                  "orientations");
  }

  root = SynthRoot();
  {
    // A non-finite keyframe is not enumerated (frame 1 of ai_001_001); a
    // matrix that is not a rotation is the file's error.
    const fs::path positions =
        root / "ai_001_001/_detail/cam_00/camera_keyframe_positions.hdf5";
    Array array = ReadHdf5Dataset(positions, "dataset");
    const double nan = std::numeric_limits<double>::quiet_NaN();
    std::memcpy(array.data.data() + 3 * 8, &nan, 8);
    WriteHdf5Dataset(positions, "dataset", array);
    const std::vector<std::string> keys = testing::KeysOf(*Open(root, "train"));
    EXPECT_EQ(
        keys,
        (std::vector<std::string>{"hypersim_ai_001_001_cam_00_0000_0002",
                                  "hypersim_ai_001_001_cam_00_0002_0000"}));
    const fs::path orientations =
        root / "ai_001_001/_detail/cam_00/camera_keyframe_orientations.hdf5";
    array = ReadHdf5Dataset(orientations, "dataset");
    const double scaled = 1.5 * array.GetAsDouble(9 * 2);
    std::memcpy(array.data.data() + 9 * 2 * 8, &scaled, 8);
    WriteHdf5Dataset(orientations, "dataset", array);
    testing::ExpectPlanningReject([&] { return Open(root); },
                                  "camera_keyframe_orientations.hdf5",
                                  "row 2");
  }

  root = SynthRoot();
  {
    const auto source = Open(root);
    ASSERT_GT(source->NumSamples(), 0u);
    // Truncated depth of frame 0 and a corrupt JPEG of frame 1, after open.
    const fs::path depth = root /
                           "ai_001_001/images/scene_cam_00_geometry_hdf5/"
                           "frame.0000.depth_meters.hdf5";
    Bytes bytes = ReadFileBytes(depth);
    bytes.resize(bytes.size() / 3);
    WriteFileBytes(depth, bytes);
    ExpectConvertFileError(*source, 0, "frame.0000.depth_meters.hdf5", "");
    const fs::path jpeg = root /
                          "ai_001_001/images/scene_cam_00_final_preview/"
                          "frame.0002.tonemap.jpg";
    WriteFileBytes(jpeg, AsBytes("not a jpeg"));
    ExpectConvertFileError(*source, 5, "frame.0002.tonemap.jpg", "");
    // A depth map of the wrong type (float32 instead of float16).
    const fs::path depth2 = root /
                            "ai_001_002/images/scene_cam_00_geometry_hdf5/"
                            "frame.0001.depth_meters.hdf5";
    WriteHdf5Dataset(depth2,
                     "dataset",
                     ArrayFromMat(cv::Mat(768, 1024, CV_32FC1, cv::Scalar(2))));
    ExpectConvertFileError(*source, 6, "frame.0001.depth_meters.hdf5", "");
  }
}

}  // namespace
}  // namespace panconvert
