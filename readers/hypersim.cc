#include "readers/hypersim.h"

#include "core/depth_flow.h"
#include "formats/file_error.h"
#include "formats/hdf5_dataset.h"
#include "formats/hypersim_csv.h"
#include "formats/shard_sample.h"
#include "pipeline/decoded_map_cache.h"
#include "readers/posed_conversion.h"
#include "synth/hypersim.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr std::string_view kDataset = "hypersim";
constexpr std::string_view kValidRule =
    "posed (depth + pose): distance depth0 finite and > 0 (NaN = no "
    "geometry), the point in front of camera 1, its projection in view "
    "(0 <= x <= W-1, 0 <= y <= H-1), and the target distance map within the "
    "relative occlusion threshold (occlusion_threshold); |u|, |v| < "
    "flow_bound_px";

nlohmann::json MatrixJson(const Eigen::MatrixXd& m) {
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < m.rows(); ++r) {
    nlohmann::json row = nlohmann::json::array();
    for (int c = 0; c < m.cols(); ++c) row.push_back(m(r, c));
    rows.push_back(row);
  }
  return rows;
}

nlohmann::json SelectionJson(const PairSelectionOptions& p) {
  return {{"window", p.window},
          {"min_covisibility", p.min_covisibility},
          {"max_covisibility", p.max_covisibility},
          {"max_rotation_degrees", p.max_rotation_degrees},
          {"min_baseline_m", p.min_baseline},
          {"pairs_per_frame", p.pairs_per_frame},
          {"depth_tolerance", p.depth_tolerance},
          {"sample_stride", p.sample_stride}};
}

// What the entries of one plan share: the enumerated trajectories and the
// cache of decoded depth maps.
struct HypersimPlan {
  std::vector<HypersimTrajectory> trajectories;
  double occlusion_threshold = 0.01;
  // Both directions of a pair, and neighbouring pairs, read the same depth
  // files; 8 maps (24 MB at 1024x768) cover the workers' neighbourhood.
  mutable DecodedMapCache depth_cache{
      8, [](const fs::path& path) { return ReadHypersimDepth(path); }};
};

struct HypersimEntry {
  PlannedSample planned;
  std::shared_ptr<const HypersimPlan> plan;        // keeps *trajectory alive
  const HypersimTrajectory* trajectory = nullptr;  // in plan->trajectories
  size_t index0 = 0, index1 = 0;  // positions in the trajectory
  std::string reverse_key;
  std::string split;
  double covisibility = 0.0;
};

std::string PairKey(const HypersimTrajectory& trajectory,
                    int frame0,
                    int frame1) {
  return MakeSampleKey("hypersim_" + trajectory.scene + "_" +
                       trajectory.camera + "_" + HypersimFrameName(frame0) +
                       "_" + HypersimFrameName(frame1));
}

// The camera of `model` in the sample's metadata: Hypersim's M_cam_from_uv,
// our ray_from_pixel, and K0 / K1 where the camera is an axis-aligned
// pinhole.
void AddCameraMeta(const HypersimCamera& model, nlohmann::json& meta) {
  meta["camera_model"] = std::string(CameraModelName(model.kModelId));
  meta["M_cam_from_uv"] = MatrixJson(model.cam_from_uv);
  // The same camera in our convention: OpenCV-frame ray = ray_from_pixel
  // [x, y, 1] at integer pixel centres (core/camera.h).
  const Matrix3d ray_from_pixel = RayFromPixelMatrix(model);
  meta["ray_from_pixel"] = MatrixJson(ray_from_pixel);
  // A K exists only when the ray matrix is an axis-aligned pinhole (no
  // tilt, no skew); tilt-shift scenes carry the ray matrix alone.
  if (ray_from_pixel(2, 0) == 0.0 && ray_from_pixel(2, 1) == 0.0 &&
      ray_from_pixel(0, 1) == 0.0 && ray_from_pixel(1, 0) == 0.0) {
    const Matrix3d k = (ray_from_pixel / ray_from_pixel(2, 2)).inverse();
    meta["K0"] = CameraMatrixJson(k(0, 0), k(1, 1), k(0, 2), k(1, 2));
    meta["K1"] = meta["K0"];
    meta["tilt_shift"] = false;
  } else {
    meta["tilt_shift"] = true;
  }
}

SampleParts ConvertHypersimEntry(const HypersimEntry& entry) {
  const HypersimPlan& plan = *entry.plan;
  const HypersimTrajectory& t = *entry.trajectory;
  const int frame0 = t.frames[entry.index0];
  const int frame1 = t.frames[entry.index1];
  const cv::Mat depth0 =
      plan.depth_cache.Get(HypersimDepthPath(t.scene_dir, t.camera, frame0));
  const cv::Mat depth1 =
      plan.depth_cache.Get(HypersimDepthPath(t.scene_dir, t.camera, frame1));
  SampleParts parts;
  parts.image0 =
      ReadSampleImage(HypersimImagePath(t.scene_dir, t.camera, frame0));
  parts.image1 =
      ReadSampleImage(HypersimImagePath(t.scene_dir, t.camera, frame1));
  const cv::Size size(t.model.width, t.model.height);
  CheckSameSize(depth0.size(), size, entry.planned.key + " depth0");
  CheckSameSize(depth1.size(), size, entry.planned.key + " depth1");
  CheckSameSize(parts.image0.size, size, entry.planned.key + " img0");
  CheckSameSize(parts.image1.size, size, entry.planned.key + " img1");

  const Rigid3d cam1_from_cam0 =
      RelativePose(t.poses[entry.index1], t.poses[entry.index0]);
  const PosedFlowRule rule{
      DepthKind::kRayDistance, plan.occlusion_threshold, kValidRule, "m", "m"};
  ReprojectPosedPair(
      {t.model, t.model, cam1_from_cam0}, depth0, depth1, rule, parts);
  parts.split = entry.split;
  parts.reverse_key = entry.reverse_key;
  nlohmann::json& meta = parts.meta;
  meta["scene"] = t.scene;
  meta["camera"] = t.camera;
  meta["frame0"] = frame0;
  meta["frame1"] = frame1;
  AddCameraMeta(t.model, meta);
  meta["meters_per_asset_unit"] = t.meters_per_asset_unit;
  meta["covisibility"] = entry.covisibility;
  meta["direction"] = entry.index0 < entry.index1 ? "forward" : "backward";
  return parts;
}

// The two entries (both directions) of `pair`; std::invalid_argument when it
// does not name two enumerated frames of one trajectory.
void AppendPairEntries(const fs::path& root,
                       const std::shared_ptr<const HypersimPlan>& plan,
                       const std::map<std::pair<std::string, std::string>,
                                      size_t>& trajectory_index,
                       const HypersimPair& pair,
                       std::vector<HypersimEntry>& entries) {
  const auto it = trajectory_index.find({pair.scene, pair.camera});
  const HypersimTrajectory* trajectory =
      it == trajectory_index.end() ? nullptr : &plan->trajectories[it->second];
  auto position = [&](int frame) -> std::optional<size_t> {
    if (trajectory == nullptr) return std::nullopt;
    const std::vector<int>& frames = trajectory->frames;
    const auto f = std::lower_bound(frames.begin(), frames.end(), frame);
    if (f == frames.end() || *f != frame) return std::nullopt;
    return static_cast<size_t>(f - frames.begin());
  };
  const std::optional<size_t> a = position(pair.frame0);
  const std::optional<size_t> b = position(pair.frame1);
  if (!a || !b || *a == *b) {
    throw std::invalid_argument(
        "hypersim: pair " + pair.scene + " " + pair.camera + " " +
        HypersimFrameName(pair.frame0) + "-" + HypersimFrameName(pair.frame1) +
        " does not name two enumerated frames (split, camera or exclusions "
        "differ from the run that wrote the pairs?)");
  }
  for (const bool forward : {true, false}) {
    HypersimEntry entry;
    entry.plan = plan;
    entry.trajectory = trajectory;
    entry.index0 = forward ? *a : *b;
    entry.index1 = forward ? *b : *a;
    const int frame0 = trajectory->frames[entry.index0];
    const int frame1 = trajectory->frames[entry.index1];
    entry.planned.key = PairKey(*trajectory, frame0, frame1);
    entry.reverse_key = PairKey(*trajectory, frame1, frame0);
    entry.planned.task = TaskKind::kPosed;
    entry.split = trajectory->splits[std::min(*a, *b)];
    entry.planned.group = entry.split;
    entry.covisibility = pair.score.covisibility;
    const fs::path& dir = trajectory->scene_dir;
    const std::string& camera = trajectory->camera;
    entry.planned.source_paths = {
        SourceNameUnderRoot(root, HypersimImagePath(dir, camera, frame0)),
        SourceNameUnderRoot(root, HypersimImagePath(dir, camera, frame1)),
        SourceNameUnderRoot(root, HypersimDepthPath(dir, camera, frame0)),
        SourceNameUnderRoot(root, HypersimDepthPath(dir, camera, frame1)),
        SourceNameUnderRoot(root, trajectory->orientations),
        SourceNameUnderRoot(root, trajectory->positions),
        SourceNameUnderRoot(root, trajectory->scene_metadata)};
    // Two tonemap JPEGs (~150 kB each) + float32 flow + valid PNG.
    entry.planned.estimated_bytes =
        2 * 150000 + uint64_t{1024} * 768 * 8 + 20000;
    entries.push_back(std::move(entry));
  }
}

// The entries of every pair: both directions of the pairs chosen by
// covisibility, or of exactly `given_pairs` when not null. Planned rejects
// first (unreadable trajectories), then per trajectory its pairs and its
// dropped views.
std::vector<HypersimEntry> HypersimEntries(
    const ReaderOptions& options,
    const HypersimOptions& hypersim,
    const std::vector<HypersimPair>* given_pairs) {
  if (!(std::isfinite(hypersim.occlusion_threshold) &&
        hypersim.occlusion_threshold > 0.0)) {
    throw std::invalid_argument(
        "hypersim: occlusion_threshold must be finite and > 0");
  }
  HypersimEnumeration enumeration =
      EnumerateHypersimTrajectories(options, hypersim);
  std::vector<HypersimTrajectorySelection> selections;
  if (given_pairs == nullptr) {
    selections = SelectHypersimTrajectoryPairs(
        options.root, enumeration, hypersim, options.planning_progress);
  }
  auto plan = std::make_shared<HypersimPlan>();
  plan->trajectories = std::move(enumeration.trajectories);
  plan->occlusion_threshold = hypersim.occlusion_threshold;
  const std::shared_ptr<const HypersimPlan> shared = plan;

  // (scene, camera) -> trajectory.
  std::map<std::pair<std::string, std::string>, size_t> trajectory_index;
  for (size_t t = 0; t < plan->trajectories.size(); ++t) {
    trajectory_index[{plan->trajectories[t].scene,
                      plan->trajectories[t].camera}] = t;
  }
  std::vector<HypersimEntry> entries;
  AppendPlanningRejects(entries, std::move(enumeration.rejects));
  if (given_pairs != nullptr) {
    for (const HypersimPair& pair : *given_pairs) {
      // A pair of an unreadable trajectory: its reject stands for it.
      if (enumeration.rejected.count({pair.scene, pair.camera}) > 0) continue;
      AppendPairEntries(options.root, shared, trajectory_index, pair, entries);
    }
  }
  for (HypersimTrajectorySelection& selection : selections) {
    for (const HypersimPair& pair : selection.pairs) {
      AppendPairEntries(options.root, shared, trajectory_index, pair, entries);
    }
    AppendPlanningRejects(entries, std::move(selection.rejects));
  }
  return entries;
}

// The reader's declared options (ReaderOptions::declared, defaults filled
// in) as HypersimOptions.
HypersimOptions HypersimOptionsFrom(const nlohmann::json& declared) {
  HypersimOptions hypersim;
  PairSelectionOptions& pairs = hypersim.pairs;
  pairs.window = declared.at("window").get<int>();
  pairs.min_covisibility = declared.at("min_covisibility").get<double>();
  pairs.max_covisibility = declared.at("max_covisibility").get<double>();
  pairs.max_rotation_degrees = declared.at("max_rotation").get<double>();
  pairs.min_baseline = declared.at("min_baseline").get<double>();
  pairs.pairs_per_frame = declared.at("pairs_per_frame").get<int>();
  hypersim.occlusion_threshold =
      declared.at("occlusion_threshold").get<double>();
  if (declared.contains("camera_parameters")) {
    hypersim.camera_parameters =
        declared.at("camera_parameters").get<std::string>();
  }
  return hypersim;
}

// The official download (docs/datasets/hypersim.md): one zip per scene,
// ai_VVV_NNN.zip holding ai_VVV_NNN/...; the camera-parameter and split
// tables come from the GitHub repository and stay beside the zips.
std::vector<OfficialArchive> HypersimOfficialArchives(const fs::path& root) {
  std::vector<OfficialArchive> archives;
  for (const fs::path& scene : ListDirectory(root, IsHypersimSceneName)) {
    const std::string name = scene.filename().string();
    archives.push_back(
        {.name = name + ".zip", .entries = {name}, .prefix = ""});
  }
  return archives;
}

ReaderSpec HypersimSpec() {
  using Kind = ReaderOptionSpec::Kind;
  const HypersimOptions defaults;
  const PairSelectionOptions& pairs = defaults.pairs;
  return ReaderSpec{
      .name = kDataset,
      .display_name = "Hypersim",
      .role = DatasetRole::kTraining,
      .tasks = {TaskKind::kPosed},
      .layout =
          "ai_VVV_NNN: distance depth HDF5 (float16), keyframe poses "
          "HDF5, per-scene M_cam_from_uv, tonemap JPG",
      .docs = "docs/datasets/hypersim.md",
      .splits = {"train", "val", "test"},
      .cameras_by_name = true,
      .split_file = true,
      .options =
          {{"camera_parameters",
            Kind::kPath,
            0.0,
            0.0,
            0.0,
            "metadata_camera_parameters.csv of the dataset's contrib folder "
            "(default: <root>/metadata_camera_parameters.csv)"},
           {"pairs_file",
            Kind::kPath,
            0.0,
            0.0,
            0.0,
            "Convert exactly these pairs (from `panconvert pairs hypersim`), "
            "both directions"},
           {"window",
            Kind::kInteger,
            static_cast<double>(pairs.window),
            1.0,
            1e6,
            "Candidate frames within +-N"},
           {"min_covisibility",
            Kind::kNumber,
            pairs.min_covisibility,
            0.0,
            1.0,
            "Lower end of the covisibility range"},
           {"max_covisibility",
            Kind::kNumber,
            pairs.max_covisibility,
            0.0,
            1.0,
            "Upper end of the covisibility range"},
           {"max_rotation",
            Kind::kNumber,
            pairs.max_rotation_degrees,
            0.0,
            360.0,
            "Largest relative rotation, degrees"},
           {"min_baseline",
            Kind::kNumber,
            pairs.min_baseline,
            0.0,
            1e9,
            "Smallest baseline, metres"},
           {"pairs_per_frame",
            Kind::kInteger,
            static_cast<double>(pairs.pairs_per_frame),
            1.0,
            1e6,
            "Pairs kept per frame"},
           {"occlusion_threshold",
            Kind::kNumber,
            defaults.occlusion_threshold,
            0.0,
            1e9,
            "Relative depth tolerance of the occlusion test"}},
      .synth = &SynthHypersim,
      .official_archives = &HypersimOfficialArchives,
  };
}

// Pairs chosen by covisibility, or exactly those of the pairs_file.
class Hypersim final : public EntryReader<HypersimEntry> {
 public:
  Hypersim() : EntryReader(HypersimSpec()) {}

 protected:
  std::vector<HypersimEntry> Enumerate(
      const ReaderOptions& options) const override {
    const HypersimOptions hypersim = HypersimOptionsFrom(options.declared);
    if (!options.declared.contains("pairs_file")) {
      return HypersimEntries(options, hypersim, nullptr);
    }
    const std::vector<HypersimPair> listed =
        ReadHypersimPairs(options.declared.at("pairs_file").get<std::string>());
    return HypersimEntries(options, hypersim, &listed);
  }
  SampleParts Convert(const HypersimEntry& entry) const override {
    return ConvertHypersimEntry(entry);
  }
  nlohmann::json ByteOptions(const ReaderOptions& options) const override {
    const HypersimOptions hypersim = HypersimOptionsFrom(options.declared);
    const fs::path split_file = HypersimSplitFilePath(options);
    return {
        {"tasks", {"posed"}},
        {"split", options.split.empty() ? "all" : options.split},
        {"camera", options.camera.empty() ? "all" : options.camera},
        {"split_file",
         split_file.empty() ? std::string("none")
                            : split_file.filename().generic_string()},
        {"camera_parameters",
         HypersimCameraParametersPath(options.root, hypersim)
             .filename()
             .generic_string()},
        {"occlusion_threshold", hypersim.occlusion_threshold},
        {"pairs",
         options.declared.contains("pairs_file")
             ? nlohmann::json("pairs file")
             : SelectionJson(hypersim.pairs)},
        {"limit", options.limit},
    };
  }
};

}  // namespace

HypersimFrame ReadHypersimFrame(const fs::path& root,
                                const std::string& scene,
                                const std::string& camera,
                                int frame,
                                const HypersimOptions& hypersim) {
  const fs::path parameters = HypersimCameraParametersPath(root, hypersim);
  const auto cameras = ReadHypersimCameraParameters(parameters);
  const auto row = cameras.find(scene);
  if (row == cameras.end()) {
    throw FileError(parameters, "has no row for scene " + scene);
  }
  const fs::path scene_dir = root / scene;
  const fs::path metadata = scene_dir / "_detail" / "metadata_scene.csv";
  HypersimFrame out;
  out.camera = row->second.Camera();
  out.meters_per_asset_unit =
      HypersimMetersPerAssetUnit(ReadHypersimSceneMetadata(metadata), metadata);
  const fs::path camera_dir = scene_dir / "_detail" / camera;
  const fs::path positions = camera_dir / "camera_keyframe_positions.hdf5";
  const auto poses = ReadHypersimKeyframePoses(
      camera_dir / "camera_keyframe_orientations.hdf5",
      positions,
      out.meters_per_asset_unit);
  if (frame < 0 || static_cast<size_t>(frame) >= poses.size() ||
      !poses[static_cast<size_t>(frame)]) {
    throw FileError(positions,
                    "has no finite keyframe " + HypersimFrameName(frame));
  }
  out.cam_from_world = *poses[static_cast<size_t>(frame)];
  out.distance = ReadHypersimDepth(HypersimDepthPath(scene_dir, camera, frame));
  return out;
}

std::vector<HypersimPair> SelectHypersimPairs(const ReaderOptions& options,
                                              const HypersimOptions& hypersim,
                                              std::vector<std::string>* dropped,
                                              const ProgressCallback& on_view) {
  // What Open checks before planning (this runs without Open).
  CheckReaderOptions(HypersimReader().spec(), options);
  CheckDatasetRoot(options.root, kDataset);
  const HypersimEnumeration enumeration =
      EnumerateHypersimTrajectories(options, hypersim);
  std::vector<HypersimPair> pairs;
  const auto note = [&](const PlannedSample& reject) {
    if (dropped != nullptr) dropped->push_back(reject.planning_error->what());
  };
  for (const PlannedSample& reject : enumeration.rejects) note(reject);
  for (const HypersimTrajectorySelection& selection :
       SelectHypersimTrajectoryPairs(
           options.root, enumeration, hypersim, on_view)) {
    pairs.insert(pairs.end(), selection.pairs.begin(), selection.pairs.end());
    for (const PlannedSample& reject : selection.rejects) note(reject);
  }
  return pairs;
}

nlohmann::json HypersimPairJson(const HypersimPair& pair) {
  return {{"dataset", std::string(kDataset)},
          {"scene", pair.scene},
          {"camera", pair.camera},
          {"frame0", pair.frame0},
          {"frame1", pair.frame1},
          {"split", pair.split},
          {"covisibility", pair.score.covisibility},
          {"covisibility_01", pair.score.covisibility_01},
          {"covisibility_10", pair.score.covisibility_10},
          {"rotation_degrees", pair.score.rotation_degrees},
          {"baseline_m", pair.score.baseline}};
}

size_t WriteHypersimPairs(const ReaderOptions& options,
                          const HypersimOptions& hypersim,
                          std::ostream& out) {
  const std::vector<HypersimPair> pairs =
      SelectHypersimPairs(options, hypersim);
  for (const HypersimPair& pair : pairs) {
    // nlohmann::json objects keep their keys sorted: stable bytes.
    out << HypersimPairJson(pair).dump() << "\n";
  }
  return pairs.size();
}

std::vector<HypersimPair> ReadHypersimPairs(const fs::path& path) {
  TextFile in = OpenTextFile(path);
  std::vector<HypersimPair> pairs;
  std::string line;
  size_t number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string where = "line " + std::to_string(number) + ": ";
    nlohmann::json json;
    try {
      json = nlohmann::json::parse(line);
    } catch (const nlohmann::json::exception& e) {
      throw FileError(path, where + "not JSON (" + e.what() + ")");
    }
    try {
      HypersimPair pair;
      if (json.contains("dataset") && json.at("dataset") != kDataset) {
        throw FileError(path, where + "dataset is not hypersim");
      }
      pair.scene = json.at("scene").get<std::string>();
      pair.camera = json.at("camera").get<std::string>();
      pair.frame0 = json.at("frame0").get<int>();
      pair.frame1 = json.at("frame1").get<int>();
      pair.split = json.value("split", std::string("unsplit"));
      pair.score.covisibility = json.value("covisibility", 0.0);
      pair.score.covisibility_01 = json.value("covisibility_01", 0.0);
      pair.score.covisibility_10 = json.value("covisibility_10", 0.0);
      pair.score.rotation_degrees = json.value("rotation_degrees", 0.0);
      pair.score.baseline = json.value("baseline_m", 0.0);
      pair.score.selected = true;
      if (!IsHypersimSceneName(pair.scene) ||
          !IsHypersimCameraName(pair.camera) || pair.frame0 < 0 ||
          pair.frame1 < 0 || pair.frame0 == pair.frame1) {
        throw FileError(path,
                        where +
                            "needs scene ai_VVV_NNN, camera cam_XX "
                            "and two different frames >= 0");
      }
      pairs.push_back(pair);
    } catch (const nlohmann::json::exception& e) {
      throw FileError(path, where + e.what());
    }
  }
  if (in.bad()) throw FileError(path, "read error");
  return pairs;
}

const Reader& HypersimReader() {
  static const Hypersim reader;
  return reader;
}

}  // namespace panconvert
