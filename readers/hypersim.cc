#include "readers/hypersim.h"

#include "core/depth_flow.h"
#include "formats/file_error.h"
#include "formats/half.h"
#include "formats/hdf5_dataset.h"
#include "formats/hypersim_csv.h"
#include "formats/shard_sample.h"
#include "pipeline/decoded_map_cache.h"
#include "synth/hypersim.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <system_error>
#include <tuple>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr std::string_view kDataset = "hypersim";
constexpr std::string_view kCameraParametersName =
    "metadata_camera_parameters.csv";
constexpr std::string_view kSplitFileName =
    "metadata_images_split_scene_v1.csv";
constexpr std::string_view kDepthSuffix = ".depth_meters.hdf5";
constexpr std::string_view kValidRule =
    "posed (depth + pose): distance depth0 finite and > 0 (NaN = no "
    "geometry), the point in front of camera 1, its projection in view "
    "(0 <= x <= W-1, 0 <= y <= H-1), and the target distance map within the "
    "relative occlusion threshold (occlusion_threshold); |u|, |v| < "
    "flow_bound_px";
constexpr std::string_view kSplits[] = {"train", "val", "test"};

bool AllDigits(std::string_view text) {
  return !text.empty() && std::all_of(text.begin(), text.end(), [](char c) {
    return std::isdigit(static_cast<unsigned char>(c)) != 0;
  });
}

// "ai_VVV_NNN".
bool IsSceneName(const std::string& name) {
  return name.size() == 10 && name.compare(0, 3, "ai_") == 0 &&
         AllDigits(std::string_view(name).substr(3, 3)) && name[6] == '_' &&
         AllDigits(std::string_view(name).substr(7, 3));
}

// "cam_XX".
bool IsCameraName(const std::string& name) {
  return name.size() == 6 && name.compare(0, 4, "cam_") == 0 &&
         AllDigits(std::string_view(name).substr(4));
}

// "frame.IIII.depth_meters.hdf5" -> IIII, else -1.
int DepthFrameId(const std::string& name) {
  if (name.size() != 6 + 4 + kDepthSuffix.size()) return -1;
  if (name.compare(0, 6, "frame.") != 0) return -1;
  if (name.compare(10, kDepthSuffix.size(), kDepthSuffix) != 0) return -1;
  const std::string digits = name.substr(6, 4);
  return AllDigits(digits) ? std::stoi(digits) : -1;
}

std::string FrameName(int frame) {
  char text[16];
  std::snprintf(text, sizeof(text), "%04d", frame);
  return text;
}

fs::path DepthPath(const fs::path& scene_dir,
                   const std::string& camera,
                   int frame) {
  return scene_dir / "images" / ("scene_" + camera + "_geometry_hdf5") /
         ("frame." + FrameName(frame) + std::string(kDepthSuffix));
}

fs::path ImagePath(const fs::path& scene_dir,
                   const std::string& camera,
                   int frame) {
  return scene_dir / "images" / ("scene_" + camera + "_final_preview") /
         ("frame." + FrameName(frame) + ".tonemap.jpg");
}

// The official split file: (scene, camera, frame) -> included + partition.
struct SplitRow {
  bool included = false;
  std::string partition;
};
using SplitTable =
    std::map<std::tuple<std::string, std::string, int>, SplitRow>;

bool ParseBool(const std::string& text,
               const fs::path& path,
               size_t line,
               const std::string& column) {
  // pandas writes True / False; accept any case and surrounding blanks.
  std::string value;
  for (const char c : text) {
    if (c != ' ' && c != '\t' && c != '\r')
      value += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  }
  if (value == "true" || value == "1") return true;
  if (value == "false" || value == "0") return false;
  throw FileError(path,
                  "line " + std::to_string(line) + ": " + column + " is '" +
                      text + "', expected True or False");
}

SplitTable ReadSplitTable(const fs::path& path) {
  const CsvTable table = ReadCsv(path);
  const size_t scene = table.Column("scene_name", path);
  const size_t camera = table.Column("camera_name", path);
  const size_t frame = table.Column("frame_id", path);
  const size_t included = table.Column("included_in_public_release", path);
  const size_t partition = table.Column("split_partition_name", path);
  SplitTable out;
  for (size_t r = 0; r < table.rows.size(); ++r) {
    const std::vector<std::string>& row = table.rows[r];
    const size_t line = r + 2;
    if (!AllDigits(row[frame]) || row[frame].size() > 6) {
      throw FileError(path,
                      "line " + std::to_string(line) + ": frame_id '" +
                          row[frame] + "' is not a frame number");
    }
    SplitRow value;
    value.included =
        ParseBool(row[included], path, line, "included_in_public_release");
    value.partition = row[partition];
    if (value.included &&
        std::find(std::begin(kSplits), std::end(kSplits), value.partition) ==
            std::end(kSplits)) {
      throw FileError(path,
                      "line " + std::to_string(line) +
                          ": split_partition_name '" + value.partition +
                          "' is not train, val or test");
    }
    out[{row[scene], row[camera], std::stoi(row[frame])}] = value;
  }
  return out;
}

// One camera trajectory of one scene, as enumerated.
struct Trajectory {
  std::string scene;
  std::string camera;
  fs::path scene_dir;
  HypersimCamera model;
  double meters_per_asset_unit = 1.0;
  std::vector<int> frames;          // enumerated frame ids, increasing
  std::vector<Rigid3d> poses;       // cam_from_world, OpenCV axes, metres
  std::vector<std::string> splits;  // per enumerated frame
  fs::path orientations, positions, scene_metadata;
};

// Keyframe poses of a camera: orientations (N, 3, 3) R_world_from_cam in
// OpenGL camera axes, positions (N, 3) camera centres in asset units.
// Returns cam_from_world in OpenCV axes with the world scaled to metres;
// rows with non-finite values are nullopt (not enumerated, as CUT3R drops
// them).
std::vector<std::optional<Rigid3d>> ReadKeyframePoses(
    const fs::path& orientations,
    const fs::path& positions,
    double meters_per_asset_unit) {
  const Array r = ReadHdf5Dataset(orientations, "dataset");
  const Array c = ReadHdf5Dataset(positions, "dataset");
  if (r.shape.size() != 3 || r.shape[1] != 3 || r.shape[2] != 3) {
    throw FileError(
        orientations,
        "dataset is " + r.ShapeString() + ", expected N x 3 x 3 rotations");
  }
  if (c.shape.size() != 2 || c.shape[1] != 3) {
    throw FileError(
        positions,
        "dataset is " + c.ShapeString() + ", expected N x 3 positions");
  }
  if (r.shape[0] != c.shape[0]) {
    throw FileError(positions,
                    "holds " + std::to_string(c.shape[0]) + " positions but " +
                        orientations.filename().string() + " holds " +
                        std::to_string(r.shape[0]) + " orientations");
  }
  std::vector<std::optional<Rigid3d>> poses(static_cast<size_t>(r.shape[0]));
  for (int64_t i = 0; i < r.shape[0]; ++i) {
    Rigid3d world_from_cam;
    bool finite = true;
    for (int k = 0; k < 9; ++k) {
      const double v = r.GetAsDouble(9 * i + k);
      finite = finite && std::isfinite(v);
      world_from_cam.rotation(k / 3, k % 3) = v;
    }
    for (int k = 0; k < 3; ++k) {
      const double v = c.GetAsDouble(3 * i + k);
      finite = finite && std::isfinite(v);
      world_from_cam.translation(k) = v * meters_per_asset_unit;
    }
    if (!finite) continue;
    // CamFromWorldFromNative checks the rotation (orthonormal to 1e-6; the
    // real ai_037_002 rows are to 4e-8): a failure is the file's.
    try {
      poses[static_cast<size_t>(i)] = CamFromWorldFromNative(
          world_from_cam, PoseDirection::kWorldFromCam, CameraAxes::kOpenGL);
    } catch (const std::invalid_argument& e) {
      throw FileError(orientations,
                      "row " + std::to_string(i) + ": " + e.what());
    }
  }
  return poses;
}

struct Enumeration {
  std::vector<Trajectory> trajectories;
  // Trajectories whose scene metadata or keyframe poses cannot be read: one
  // planned reject each (their pairs cannot be known), in enumeration order.
  std::vector<PlannedSample> rejects;
  std::set<std::pair<std::string, std::string>> rejected;  // (scene, camera)
  fs::path camera_parameters;
  fs::path split_file;  // empty when absent
};

// The planned reject of a trajectory that cannot be read (`error` names the
// file): it stands for every posed pair of the trajectory.
PlannedSample TrajectoryReject(const fs::path& root,
                               const Trajectory& trajectory,
                               const std::string& split,
                               size_t num_frames,
                               const FileError& error) {
  PlannedSample planned;
  planned.key = MakeSampleKey("hypersim_" + trajectory.scene + "_" +
                              trajectory.camera + "_unreadable");
  planned.task = TaskKind::kPosed;
  planned.group = split;
  planned.source_paths = {SourcePathForReject(root, error.path())};
  return PlanningReject(
      std::move(planned),
      error,
      "every posed pair of " + trajectory.scene + " " + trajectory.camera +
          " (" + std::to_string(num_frames) +
          " frames) is dropped: its pairs cannot be known without this "
          "file, so this one reject stands for them");
}

// The camera model and scale of a scene; FileError naming the file that
// lacks them.
void ReadSceneCamera(const std::map<std::string, HypersimSceneCamera>& cameras,
                     const fs::path& camera_parameters,
                     const std::string& scene,
                     const fs::path& scene_metadata,
                     Trajectory& trajectory) {
  const auto row = cameras.find(scene);
  if (row == cameras.end()) {
    throw FileError(camera_parameters, "has no row for scene " + scene);
  }
  trajectory.model = row->second.Camera();
  trajectory.meters_per_asset_unit = HypersimMetersPerAssetUnit(
      ReadHypersimSceneMetadata(scene_metadata), scene_metadata);
}

// Fills trajectory.frames / poses / splits from the keyframe pose files for
// the enumerated `frames`; FileError when they cannot be read.
void ReadTrajectoryPoses(const fs::path& root,
                         const std::vector<int>& frames,
                         const std::vector<std::string>& splits,
                         Trajectory& trajectory) {
  const std::vector<std::optional<Rigid3d>> poses =
      ReadKeyframePoses(trajectory.orientations,
                        trajectory.positions,
                        trajectory.meters_per_asset_unit);
  for (size_t i = 0; i < frames.size(); ++i) {
    const size_t frame = static_cast<size_t>(frames[i]);
    if (frame >= poses.size()) {
      throw FileError(
          trajectory.positions,
          "holds " + std::to_string(poses.size()) + " keyframes but " +
              RelativeToRoot(
                  root,
                  DepthPath(
                      trajectory.scene_dir, trajectory.camera, frames[i])) +
              " exists");
    }
    if (!poses[frame]) continue;  // non-finite pose
    trajectory.frames.push_back(frames[i]);
    trajectory.poses.push_back(*poses[frame]);
    trajectory.splits.push_back(splits[i]);
  }
}

// The frames of one trajectory that the split rules keep (every frame
// without a split file; else those the file lists as included, of
// options.split when given), from the depth maps' file names alone, with
// their splits.
void ListTrajectoryFrames(const ReaderOptions& options,
                          const std::optional<SplitTable>& split_table,
                          const Trajectory& trajectory,
                          const fs::path& depth_dir,
                          std::vector<int>& frames,
                          std::vector<std::string>& splits) {
  for (const fs::path& depth : ListDirectory(depth_dir)) {
    const int frame = DepthFrameId(depth.filename().string());
    if (frame < 0) continue;
    std::string split = "unsplit";
    if (split_table) {
      const auto it =
          split_table->find({trajectory.scene, trajectory.camera, frame});
      // Frames the official file does not list, or lists as excluded,
      // are not enumerated.
      if (it == split_table->end() || !it->second.included) continue;
      split = it->second.partition;
    }
    if (!options.split.empty() && split != options.split) continue;
    frames.push_back(frame);
    splits.push_back(split);
  }
}

// Adds the trajectory of `camera_dir` (<scene>/_detail/cam_XX) to `out`
// when it has two usable frames, or its planned reject when its scene
// metadata or poses cannot be read.
void AddTrajectory(const ReaderOptions& options,
                   const std::map<std::string, HypersimSceneCamera>& cameras,
                   const std::optional<SplitTable>& split_table,
                   const fs::path& camera_dir,
                   Enumeration& out) {
  const fs::path detail = camera_dir.parent_path();
  Trajectory trajectory;
  trajectory.scene_dir = detail.parent_path();
  trajectory.scene = trajectory.scene_dir.filename().string();
  trajectory.camera = camera_dir.filename().string();
  trajectory.scene_metadata = detail / "metadata_scene.csv";
  trajectory.orientations = camera_dir / "camera_keyframe_orientations.hdf5";
  trajectory.positions = camera_dir / "camera_keyframe_positions.hdf5";
  const fs::path depth_dir = trajectory.scene_dir / "images" /
                             ("scene_" + trajectory.camera + "_geometry_hdf5");
  std::error_code error;
  if (!fs::is_directory(depth_dir, error)) return;
  std::vector<int> frames;
  std::vector<std::string> splits;
  ListTrajectoryFrames(
      options, split_table, trajectory, depth_dir, frames, splits);
  if (frames.size() < 2) return;
  try {
    ReadSceneCamera(cameras,
                    out.camera_parameters,
                    trajectory.scene,
                    trajectory.scene_metadata,
                    trajectory);
    ReadTrajectoryPoses(options.root, frames, splits, trajectory);
  } catch (const FileError& e) {
    out.rejects.push_back(TrajectoryReject(
        options.root, trajectory, splits.front(), frames.size(), e));
    out.rejected.insert({trajectory.scene, trajectory.camera});
    return;
  }
  if (trajectory.frames.size() >= 2) {
    out.trajectories.push_back(std::move(trajectory));
  }
}

// The camera table: the declared camera_parameters, else the root's.
fs::path CameraParametersPath(const fs::path& root,
                              const HypersimOptions& hypersim) {
  return hypersim.camera_parameters.empty() ? root / kCameraParametersName
                                            : hypersim.camera_parameters;
}

// --split-file, else the official split file under the root when present,
// else empty.
fs::path SplitFilePath(const ReaderOptions& options) {
  std::error_code error;
  if (options.split_file.empty() &&
      fs::exists(options.root / kSplitFileName, error)) {
    return options.root / kSplitFileName;
  }
  return options.split_file;
}

Enumeration EnumerateTrajectories(const ReaderOptions& options,
                                  const HypersimOptions& hypersim) {
  if (!options.camera.empty() && !IsCameraName(options.camera)) {
    throw std::invalid_argument("unknown --camera '" + options.camera +
                                "' for hypersim (accepted: cam_XX, e.g. "
                                "cam_00)");
  }
  hypersim.pairs.Check();

  Enumeration out;
  const std::vector<fs::path> scenes =
      ListDirectory(options.root, [&](const std::string& name) {
        return IsSceneName(name) && fs::is_directory(options.root / name);
      });
  if (scenes.empty()) {
    throw FileError(options.root,
                    "holds no ai_VVV_NNN scene folder (Hypersim layout)");
  }
  out.camera_parameters = CameraParametersPath(options.root, hypersim);
  std::error_code error;
  if (!fs::exists(out.camera_parameters, error)) {
    throw FileError(out.camera_parameters,
                    "not found: Hypersim's per-scene cameras "
                    "(contrib/mikeroberts3000/metadata_camera_parameters.csv) "
                    "are required; a fixed pinhole is wrong for tilt-shift "
                    "scenes");
  }
  // The camera table and the split file serve every scene: without them
  // nothing can be enumerated, so their errors end the run.
  const auto cameras = ReadHypersimCameraParameters(out.camera_parameters);

  const fs::path split_path = SplitFilePath(options);
  if (split_path.empty() && !options.split.empty()) {
    throw FileError(options.root / kSplitFileName,
                    "not found: --split " + options.split +
                        " needs the official split file (or --split-file)");
  }
  std::optional<SplitTable> split_table;
  if (!split_path.empty()) split_table = ReadSplitTable(split_path);
  out.split_file = split_path;

  for (const fs::path& scene_dir : scenes) {
    const fs::path detail = scene_dir / "_detail";
    std::vector<fs::path> camera_dirs;
    if (fs::is_directory(detail, error)) {
      camera_dirs = ListDirectory(detail, [&](const std::string& name) {
        return IsCameraName(name) && fs::is_directory(detail / name) &&
               (options.camera.empty() || name == options.camera);
      });
    }
    for (const fs::path& camera_dir : camera_dirs) {
      AddTrajectory(options, cameras, split_table, camera_dir, out);
    }
  }
  return out;
}

// What pair selection made of one trajectory: its pairs, and one planned
// reject per view whose depth could not be read.
struct TrajectorySelection {
  std::vector<HypersimPair> pairs;
  std::vector<PlannedSample> rejects;
};

// Pair selection over every trajectory (in parallel over trajectories; the
// result order is the enumeration order).
std::vector<TrajectorySelection> SelectPairs(
    const fs::path& root,
    const Enumeration& enumeration,
    const HypersimOptions& hypersim,
    const ProgressCallback& on_view = {}) {
  std::vector<TrajectorySelection> per_trajectory(
      enumeration.trajectories.size());
  uint64_t views = 0;
  for (const Trajectory& trajectory : enumeration.trajectories)
    views += trajectory.frames.size();
  ProgressCounter progress(on_view, views);
  tbb::parallel_for(size_t{0}, enumeration.trajectories.size(), [&](size_t t) {
    const Trajectory& trajectory = enumeration.trajectories[t];
    std::atomic<uint64_t> loaded{0};  // views are read in parallel
    auto depth_path = [&](int k) {
      return DepthPath(trajectory.scene_dir,
                       trajectory.camera,
                       trajectory.frames[static_cast<size_t>(k)]);
    };
    auto load = [&](int k) {
      // Stops the whole selection (tbb rethrows in the caller).
      progress.ThrowIfStopped();
      if (++loaded <= trajectory.frames.size()) progress.Advance();
      PosedView view;
      view.camera = trajectory.model;
      view.cam_from_world = trajectory.poses[static_cast<size_t>(k)];
      view.depth = ReadHypersimDepth(depth_path(k));
      if (view.depth.cols != trajectory.model.width ||
          view.depth.rows != trajectory.model.height) {
        throw FileError(depth_path(k),
                        "depth is " + std::to_string(view.depth.cols) + "x" +
                            std::to_string(view.depth.rows) +
                            " but the scene's camera "
                            "is " +
                            std::to_string(trajectory.model.width) + "x" +
                            std::to_string(trajectory.model.height));
      }
      view.kind = DepthKind::kRayDistance;
      return view;
    };
    const int num_frames = static_cast<int>(trajectory.frames.size());
    const PosedPairSelection selection =
        SelectPosedPairsOfReadableViews(num_frames, load, hypersim.pairs);
    for (const ScoredPair& score : selection.pairs) {
      HypersimPair pair;
      pair.scene = trajectory.scene;
      pair.camera = trajectory.camera;
      pair.frame0 = trajectory.frames[static_cast<size_t>(score.frame0)];
      pair.frame1 = trajectory.frames[static_cast<size_t>(score.frame1)];
      pair.score = score;
      // A pair across partitions cannot occur with the official file (one
      // partition per scene); name the first frame's.
      pair.split = trajectory.splits[static_cast<size_t>(score.frame0)];
      per_trajectory[t].pairs.push_back(pair);
    }
    // Views the selection never needed to read count as done.
    if (loaded.load() < trajectory.frames.size())
      progress.Advance(trajectory.frames.size() - loaded.load());
    // One partition per scene in the official file: the first frame's.
    PlannedSample base;
    base.task = TaskKind::kPosed;
    base.group = trajectory.splits.front();
    per_trajectory[t].rejects = DroppedViewRejects(
        selection,
        base,
        root,
        "hypersim_" + trajectory.scene + "_" + trajectory.camera + "_",
        num_frames,
        [&](int k) {
          return FrameName(trajectory.frames[static_cast<size_t>(k)]);
        },
        hypersim.pairs.window);
  });
  progress.ThrowIfStopped();
  return per_trajectory;
}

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
  std::vector<Trajectory> trajectories;
  double occlusion_threshold = 0.01;
  // Both directions of a pair, and neighbouring pairs, read the same depth
  // files; 8 maps (24 MB at 1024x768) cover the workers' neighbourhood.
  mutable DecodedMapCache depth_cache{
      8, [](const fs::path& path) { return ReadHypersimDepth(path); }};
};

struct HypersimEntry {
  PlannedSample planned;
  std::shared_ptr<const HypersimPlan> plan;  // keeps *trajectory alive
  const Trajectory* trajectory = nullptr;    // in plan->trajectories
  size_t index0 = 0, index1 = 0;             // positions in the trajectory
  std::string reverse_key;
  std::string split;
  double covisibility = 0.0;
};

std::string PairKey(const Trajectory& trajectory, int frame0, int frame1) {
  return MakeSampleKey("hypersim_" + trajectory.scene + "_" +
                       trajectory.camera + "_" + FrameName(frame0) + "_" +
                       FrameName(frame1));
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
  const Trajectory& t = *entry.trajectory;
  const int frame0 = t.frames[entry.index0];
  const int frame1 = t.frames[entry.index1];
  const cv::Mat depth0 =
      plan.depth_cache.Get(DepthPath(t.scene_dir, t.camera, frame0));
  const cv::Mat depth1 =
      plan.depth_cache.Get(DepthPath(t.scene_dir, t.camera, frame1));
  SampleParts parts;
  parts.image0 = ReadSampleImage(ImagePath(t.scene_dir, t.camera, frame0));
  parts.image1 = ReadSampleImage(ImagePath(t.scene_dir, t.camera, frame1));
  const cv::Size size(t.model.width, t.model.height);
  CheckSameSize(depth0.size(), size, entry.planned.key + " depth0");
  CheckSameSize(depth1.size(), size, entry.planned.key + " depth1");
  CheckSameSize(parts.image0.size, size, entry.planned.key + " img0");
  CheckSameSize(parts.image1.size, size, entry.planned.key + " img1");

  const Rigid3d cam1_from_cam0 =
      RelativePose(t.poses[entry.index1], t.poses[entry.index0]);
  DepthToFlowOptions flow_options;
  flow_options.occlusion_threshold = plan.occlusion_threshold;
  parts.flow = DepthPoseToFlow(t.model,
                               depth0,
                               t.model,
                               cam1_from_cam0,
                               DepthKind::kRayDistance,
                               depth1,
                               flow_options)
                   .flow;
  parts.split = entry.split;
  parts.reverse_key = entry.reverse_key;
  parts.valid_rule = kValidRule;
  nlohmann::json& meta = parts.meta;
  meta["scene"] = t.scene;
  meta["camera"] = t.camera;
  meta["frame0"] = frame0;
  meta["frame1"] = frame1;
  AddCameraMeta(t.model, meta);
  meta["T_10"] = MatrixJson(cam1_from_cam0.ToMatrix());
  meta["pose_unit"] = "m";
  meta["depth_unit"] = "m";
  meta["depth_kind"] = "ray_distance";
  meta["meters_per_asset_unit"] = t.meters_per_asset_unit;
  meta["occlusion_threshold"] = plan.occlusion_threshold;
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
  const Trajectory* trajectory =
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
        FrameName(pair.frame0) + "-" + FrameName(pair.frame1) +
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
        RelativeToRoot(root, ImagePath(dir, camera, frame0)),
        RelativeToRoot(root, ImagePath(dir, camera, frame1)),
        RelativeToRoot(root, DepthPath(dir, camera, frame0)),
        RelativeToRoot(root, DepthPath(dir, camera, frame1)),
        RelativeToRoot(root, trajectory->orientations),
        RelativeToRoot(root, trajectory->positions),
        RelativeToRoot(root, trajectory->scene_metadata)};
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
  Enumeration enumeration = EnumerateTrajectories(options, hypersim);
  std::vector<TrajectorySelection> selections;
  if (given_pairs == nullptr) {
    selections = SelectPairs(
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
  for (TrajectorySelection& selection : selections) {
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
      .passes = {},
      .cameras = {},
      .cameras_by_name = true,
      .exclusion_file = false,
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
    const fs::path split_file = SplitFilePath(options);
    return {
        {"tasks", {"posed"}},
        {"split", options.split.empty() ? "all" : options.split},
        {"camera", options.camera.empty() ? "all" : options.camera},
        {"split_file",
         split_file.empty() ? std::string("none")
                            : split_file.filename().generic_string()},
        {"camera_parameters",
         CameraParametersPath(options.root, hypersim)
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
  const fs::path parameters = CameraParametersPath(root, hypersim);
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
  const auto poses =
      ReadKeyframePoses(camera_dir / "camera_keyframe_orientations.hdf5",
                        positions,
                        out.meters_per_asset_unit);
  if (frame < 0 || static_cast<size_t>(frame) >= poses.size() ||
      !poses[static_cast<size_t>(frame)]) {
    throw FileError(positions, "has no finite keyframe " + FrameName(frame));
  }
  out.cam_from_world = *poses[static_cast<size_t>(frame)];
  out.distance = ReadHypersimDepth(DepthPath(scene_dir, camera, frame));
  return out;
}

std::vector<HypersimPair> SelectHypersimPairs(const ReaderOptions& options,
                                              const HypersimOptions& hypersim,
                                              std::vector<std::string>* dropped,
                                              const ProgressCallback& on_view) {
  // What Open checks before planning (this runs without Open).
  CheckReaderOptions(HypersimReader().spec(), options);
  CheckDatasetRoot(options.root, kDataset);
  const Enumeration enumeration = EnumerateTrajectories(options, hypersim);
  std::vector<HypersimPair> pairs;
  const auto note = [&](const PlannedSample& reject) {
    if (dropped != nullptr) dropped->push_back(reject.planning_error->what());
  };
  for (const PlannedSample& reject : enumeration.rejects) note(reject);
  for (const TrajectorySelection& selection :
       SelectPairs(options.root, enumeration, hypersim, on_view)) {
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
  std::ifstream in = OpenTextFile(path);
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
      if (!IsSceneName(pair.scene) || !IsCameraName(pair.camera) ||
          pair.frame0 < 0 || pair.frame1 < 0 || pair.frame0 == pair.frame1) {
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
