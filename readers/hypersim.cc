#include "readers/hypersim.h"

#include "core/depth_flow.h"
#include "formats/file_error.h"
#include "formats/half.h"
#include "formats/hdf5_dataset.h"
#include "formats/hypersim_csv.h"
#include "formats/shard_sample.h"
#include "pipeline/decoded_map_cache.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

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
  planned.dataset = std::string(kDataset);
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

Enumeration EnumerateTrajectories(const ReaderOptions& options,
                                  const HypersimOptions& hypersim) {
  CheckDatasetRoot(options.root, kDataset);
  if (!options.tasks.empty() && options.tasks.count(TaskKind::kPosed) == 0) {
    throw std::invalid_argument(
        "hypersim ships no optical flow or stereo: its pairs are posed "
        "(depth + pose); use --tasks posed");
  }
  CheckChoice(kDataset,
              "split",
              options.split,
              {std::begin(kSplits), std::end(kSplits)});
  CheckChoice(kDataset, "pass", options.pass, {});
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
  out.camera_parameters = hypersim.camera_parameters.empty()
                              ? options.root / kCameraParametersName
                              : hypersim.camera_parameters;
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

  fs::path split_path = options.split_file;
  if (split_path.empty() && fs::exists(options.root / kSplitFileName, error)) {
    split_path = options.root / kSplitFileName;
  }
  if (split_path.empty() && !options.split.empty()) {
    throw FileError(options.root / kSplitFileName,
                    "not found: --split " + options.split +
                        " needs the official split file (or --split-file)");
  }
  SplitTable split_table;
  if (!split_path.empty()) split_table = ReadSplitTable(split_path);
  out.split_file = split_path;

  for (const fs::path& scene_dir : scenes) {
    const std::string scene = scene_dir.filename().string();
    const fs::path detail = scene_dir / "_detail";
    std::vector<fs::path> camera_dirs;
    if (fs::is_directory(detail, error)) {
      camera_dirs = ListDirectory(detail, [&](const std::string& name) {
        return IsCameraName(name) && fs::is_directory(detail / name) &&
               (options.camera.empty() || name == options.camera);
      });
    }
    for (const fs::path& camera_dir : camera_dirs) {
      Trajectory trajectory;
      trajectory.scene = scene;
      trajectory.camera = camera_dir.filename().string();
      trajectory.scene_dir = scene_dir;
      trajectory.scene_metadata = detail / "metadata_scene.csv";
      trajectory.orientations =
          camera_dir / "camera_keyframe_orientations.hdf5";
      trajectory.positions = camera_dir / "camera_keyframe_positions.hdf5";
      const fs::path depth_dir =
          scene_dir / "images" /
          ("scene_" + trajectory.camera + "_geometry_hdf5");
      if (!fs::is_directory(depth_dir, error)) continue;
      // The frames the split rules keep, from file names alone.
      std::vector<int> frames;
      std::vector<std::string> splits;
      for (const fs::path& depth : ListDirectory(depth_dir)) {
        const int frame = DepthFrameId(depth.filename().string());
        if (frame < 0) continue;
        std::string split = "unsplit";
        if (!split_path.empty()) {
          const auto it = split_table.find({scene, trajectory.camera, frame});
          // Frames the official file does not list, or lists as excluded,
          // are not enumerated.
          if (it == split_table.end() || !it->second.included) continue;
          split = it->second.partition;
        }
        if (!options.split.empty() && split != options.split) continue;
        frames.push_back(frame);
        splits.push_back(split);
      }
      if (frames.size() < 2) continue;
      try {
        ReadSceneCamera(cameras,
                        out.camera_parameters,
                        scene,
                        trajectory.scene_metadata,
                        trajectory);
        ReadTrajectoryPoses(options.root, frames, splits, trajectory);
      } catch (const FileError& e) {
        out.rejects.push_back(TrajectoryReject(
            options.root, trajectory, splits.front(), frames.size(), e));
        out.rejected.insert({scene, trajectory.camera});
        continue;
      }
      if (trajectory.frames.size() >= 2) {
        out.trajectories.push_back(std::move(trajectory));
      }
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
    base.dataset = std::string(kDataset);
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

struct HypersimEntry {
  PlannedSample planned;
  const Trajectory* trajectory = nullptr;  // owned by the source
  size_t index0 = 0, index1 = 0;           // positions in the trajectory
  std::string reverse_key;
  std::string split;
  double covisibility = 0.0;
};

std::string PairKey(const Trajectory& trajectory, int frame0, int frame1) {
  return MakeSampleKey("hypersim_" + trajectory.scene + "_" +
                       trajectory.camera + "_" + FrameName(frame0) + "_" +
                       FrameName(frame1));
}

class HypersimSource : public EntrySampleSource<HypersimEntry> {
 public:
  // Entries point into *trajectories, which the source keeps alive.
  HypersimSource(std::vector<HypersimEntry> entries,
                 nlohmann::json byte_options,
                 std::shared_ptr<const std::vector<Trajectory>> trajectories,
                 double occlusion_threshold)
      : EntrySampleSource(std::move(entries), std::move(byte_options)),
        trajectories_(std::move(trajectories)),
        occlusion_threshold_(occlusion_threshold) {}

 protected:
  Sample ConvertEntry(const HypersimEntry& entry) const override {
    const Trajectory& t = *entry.trajectory;
    const int frame0 = t.frames[entry.index0];
    const int frame1 = t.frames[entry.index1];
    const fs::path depth0_path = DepthPath(t.scene_dir, t.camera, frame0);
    const fs::path depth1_path = DepthPath(t.scene_dir, t.camera, frame1);
    const cv::Mat depth0 = depth_cache_.Get(depth0_path);
    const cv::Mat depth1 = depth_cache_.Get(depth1_path);
    SampleImage image0 =
        ReadSampleImage(ImagePath(t.scene_dir, t.camera, frame0));
    SampleImage image1 =
        ReadSampleImage(ImagePath(t.scene_dir, t.camera, frame1));
    const cv::Size size(t.model.width, t.model.height);
    CheckSameSize(depth0.size(), size, entry.planned.key + " depth0");
    CheckSameSize(depth1.size(), size, entry.planned.key + " depth1");
    CheckSameSize(image0.size, size, entry.planned.key + " img0");
    CheckSameSize(image1.size, size, entry.planned.key + " img1");

    const Rigid3d cam1_from_cam0 =
        RelativePose(t.poses[entry.index1], t.poses[entry.index0]);
    DepthToFlowOptions flow_options;
    flow_options.occlusion_threshold = occlusion_threshold_;
    DepthToFlowResult result = DepthPoseToFlow(t.model,
                                               depth0,
                                               t.model,
                                               cam1_from_cam0,
                                               DepthKind::kRayDistance,
                                               depth1,
                                               flow_options);
    FinalizeFlowField(result.flow);

    Sample sample;
    sample.key = entry.planned.key;
    sample.image0 = std::move(image0.bytes);
    sample.image1 = std::move(image1.bytes);
    sample.image0_ext = image0.ext;
    sample.image1_ext = image1.ext;
    sample.flow = std::move(result.flow);
    nlohmann::json& meta = sample.meta;
    meta = BaseSampleMeta(
        entry.planned, entry.split, entry.reverse_key, size, size, kValidRule);
    meta["scene"] = t.scene;
    meta["camera"] = t.camera;
    meta["frame0"] = frame0;
    meta["frame1"] = frame1;
    meta["camera_model"] = std::string(CameraModelName(t.model.kModelId));
    meta["M_cam_from_uv"] = MatrixJson(t.model.cam_from_uv);
    // The same camera in our convention: OpenCV-frame ray = ray_from_pixel
    // [x, y, 1] at integer pixel centres (core/camera.h).
    const Matrix3d ray_from_pixel = RayFromPixelMatrix(t.model);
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
    meta["T_10"] = MatrixJson(cam1_from_cam0.ToMatrix());
    meta["pose_unit"] = "m";
    meta["depth_unit"] = "m";
    meta["depth_kind"] = "ray_distance";
    meta["meters_per_asset_unit"] = t.meters_per_asset_unit;
    meta["occlusion_threshold"] = occlusion_threshold_;
    meta["covisibility"] = entry.covisibility;
    meta["direction"] = entry.index0 < entry.index1 ? "forward" : "backward";
    return sample;
  }

 private:
  std::shared_ptr<const std::vector<Trajectory>> trajectories_;
  double occlusion_threshold_;
  // Both directions of a pair, and neighbouring pairs, read the same depth
  // files; 8 maps (24 MB at 1024x768) cover the workers' neighbourhood.
  mutable DecodedMapCache depth_cache_{
      8, [](const fs::path& path) { return ReadHypersimDepth(path); }};
};

// ---------------------------------------------------------------------------
// Synthetic Hypersim.

// meters_per_asset_unit of the synthetic scenes (inches, as ai_001_001).
constexpr double kSynthMetersPerAssetUnit = 0.0254;

// The ray caster's demo scene seen by Hypersim's 60-degree camera
// (M_cam_from_uv = diag(tan 30, 0.75 tan 30, -1)); scene 0 (and every even
// scene) is tilt-shifted like ai_037_002: a lens shift in the first two rows
// and a tilt in the third (not (0, 0, -1)).
Matrix3d SynthCamFromUv(int scene_index) {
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

// An OpenGL-style M_proj consistent with M_cam_from_uv: clip (x, y, w) =
// M_cam_from_uv^-1 X (so u = x / w, v = y / w), z from near 0.1, far 1000.
Matrix4d SynthProj(const Matrix3d& cam_from_uv) {
  const Matrix3d inverse = cam_from_uv.inverse();
  const double near = 0.1, far = 1000.0;
  Matrix4d proj = Matrix4d::Zero();
  proj.block<1, 3>(0, 0) = inverse.row(0);
  proj.block<1, 3>(1, 0) = inverse.row(1);
  proj.block<1, 3>(3, 0) = inverse.row(2);
  proj(2, 2) = -(far + near) / (far - near);
  proj(2, 3) = -2.0 * far * near / (far - near);
  return proj;
}

SynthTrajectoryOptions SynthMotion() {
  SynthTrajectoryOptions motion;
  motion.step = 0.25;
  motion.turn_degrees = 2.5;
  return motion;
}

std::string Exact(double value) {
  char text[40];
  std::snprintf(text, sizeof(text), "%.17g", value);
  return text;
}

Array DoubleArray(std::vector<int64_t> shape, const std::vector<double>& v) {
  Array array;
  array.shape = std::move(shape);
  array.dtype = DType::kFloat64;
  array.data.resize(v.size() * sizeof(double));
  std::memcpy(array.data.data(), v.data(), array.data.size());
  return array;
}

// Hypersim's depth_meters: float16 distance, NaN where the ray escapes.
Array HalfDistance(const cv::Mat& distance64) {
  Array array;
  array.shape = {distance64.rows, distance64.cols};
  array.dtype = DType::kFloat16;
  array.data.resize(distance64.total() * 2);
  size_t k = 0;
  for (int y = 0; y < distance64.rows; ++y) {
    for (int x = 0; x < distance64.cols; ++x, ++k) {
      const double d = distance64.at<double>(y, x);
      const uint16_t bits = FloatToHalf(
          std::isfinite(d) ? static_cast<float>(d)
                           : std::numeric_limits<float>::quiet_NaN());
      array.data[2 * k] = static_cast<uint8_t>(bits & 0xff);
      array.data[2 * k + 1] = static_cast<uint8_t>(bits >> 8);
    }
  }
  return array;
}

void CreateFolder(const fs::path& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) throw FileError(dir, "cannot create folder: " + error.message());
}

void SynthHypersim(const SynthOptions& options) {
  if (options.out.empty()) {
    throw std::invalid_argument("synth hypersim: --out is required");
  }
  if (options.sequences < 1 || options.frames < 1 || options.sequences > 999 ||
      options.frames > 9999) {
    throw std::invalid_argument(
        "synth hypersim: sequences in [1, 999] and frames in [1, 9999]");
  }
  CreateFolder(options.out);
  const Scene scene = MakeSynthScene(options.seed);
  const std::string camera = "cam_00";
  std::string camera_csv =
      "scene_name,settings_output_img_height,settings_output_img_width,"
      "settings_units_info_meters_scale";
  for (int i = 0; i < 9; ++i)
    camera_csv +=
        ",M_cam_from_uv_" + std::to_string(i / 3) + std::to_string(i % 3);
  for (int i = 0; i < 16; ++i)
    camera_csv += ",M_proj_" + std::to_string(i / 4) + std::to_string(i % 4);
  camera_csv += "\n";
  std::string split_csv =
      "scene_name,camera_name,frame_id,included_in_public_release,"
      "exclude_reason,split_partition_name\n";

  SynthFrames frames_written(options,
                             static_cast<uint64_t>(options.sequences) *
                                 static_cast<uint64_t>(options.frames));
  for (int s = 0; s < options.sequences; ++s) {
    char name[32];
    std::snprintf(name, sizeof(name), "ai_001_%03d", s + 1);
    const fs::path scene_dir = options.out / name;
    const fs::path detail = scene_dir / "_detail";
    CreateFolder(detail / camera);
    const fs::path depth_dir =
        scene_dir / "images" / ("scene_" + camera + "_geometry_hdf5");
    const fs::path image_dir =
        scene_dir / "images" / ("scene_" + camera + "_final_preview");
    CreateFolder(depth_dir);
    CreateFolder(image_dir);

    const Matrix3d cam_from_uv = SynthCamFromUv(s);
    const HypersimCamera model{1024, 768, cam_from_uv};
    const Matrix4d proj = SynthProj(cam_from_uv);
    camera_csv +=
        std::string(name) + ",768.0,1024.0," + Exact(kSynthMetersPerAssetUnit);
    // (Appended piecewise: GCC 12 warns falsely on "," + std::string.)
    for (int i = 0; i < 9; ++i) {
      camera_csv.append(",").append(Exact(cam_from_uv(i / 3, i % 3)));
    }
    for (int i = 0; i < 16; ++i) {
      camera_csv.append(",").append(Exact(proj(i / 4, i % 4)));
    }
    camera_csv += "\n";

    WriteFileBytes(detail / "metadata_scene.csv",
                   AsBytes("parameter_name,parameter_value\n"
                           "meters_per_asset_unit," +
                           Exact(kSynthMetersPerAssetUnit) + "\n"));
    WriteFileBytes(detail / "metadata_cameras.csv",
                   AsBytes("camera_name\n" + camera + "\n"));

    const std::vector<Rigid3d> poses =
        SynthTrajectory(options.seed, s, options.frames, SynthMotion());
    const Matrix3d opengl_to_opencv = OpenCVFromCameraAxes(CameraAxes::kOpenGL);
    std::vector<double> orientations, positions;
    for (int f = 0; f < options.frames; ++f) {
      const Rigid3d& cam_from_world = poses[static_cast<size_t>(f)];
      // X_world = R_wc_cv X_cv = R_wc_cv S X_gl: Hypersim's R_world_from_cam.
      const Matrix3d world_from_cam =
          cam_from_world.rotation.transpose() * opengl_to_opencv;
      const Vector3d centre =
          -(cam_from_world.rotation.transpose() * cam_from_world.translation);
      for (int k = 0; k < 9; ++k)
        orientations.push_back(world_from_cam(k / 3, k % 3));
      for (int k = 0; k < 3; ++k)
        positions.push_back(centre(k) / kSynthMetersPerAssetUnit);

      const RenderResult render =
          Render(scene, RayCastCamera(model, cam_from_world));
      const std::string frame = "frame." + FrameName(f);
      WriteHdf5Dataset(depth_dir / (frame + std::string(kDepthSuffix)),
                       "dataset",
                       HalfDistance(render.distance64),
                       4);
      WriteFileBytes(image_dir / (frame + ".tonemap.jpg"),
                     EncodeJpeg(render.image));
      split_csv += std::string(name) + "," + camera + "," + std::to_string(f) +
                   ",True,," + std::string(kSplits[s % 3]) + "\n";
      frames_written.Written();
    }
    WriteHdf5Dataset(detail / camera / "camera_keyframe_orientations.hdf5",
                     "dataset",
                     DoubleArray({options.frames, 3, 3}, orientations));
    WriteHdf5Dataset(detail / camera / "camera_keyframe_positions.hdf5",
                     "dataset",
                     DoubleArray({options.frames, 3}, positions));
  }
  WriteFileBytes(options.out / kCameraParametersName, AsBytes(camera_csv));
  WriteFileBytes(options.out / kSplitFileName, AsBytes(split_csv));
}

// The two entries (both directions) of `pair`; std::invalid_argument when it
// does not name two enumerated frames of one trajectory.
void AppendPairEntries(const fs::path& root,
                       const std::vector<Trajectory>& trajectories,
                       const std::map<std::pair<std::string, std::string>,
                                      size_t>& trajectory_index,
                       const HypersimPair& pair,
                       std::vector<HypersimEntry>& entries) {
  const auto it = trajectory_index.find({pair.scene, pair.camera});
  const Trajectory* trajectory =
      it == trajectory_index.end() ? nullptr : &trajectories[it->second];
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
    entry.trajectory = trajectory;
    entry.index0 = forward ? *a : *b;
    entry.index1 = forward ? *b : *a;
    const int frame0 = trajectory->frames[entry.index0];
    const int frame1 = trajectory->frames[entry.index1];
    entry.planned.key = PairKey(*trajectory, frame0, frame1);
    entry.reverse_key = PairKey(*trajectory, frame1, frame0);
    entry.planned.dataset = std::string(kDataset);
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

}  // namespace

std::unique_ptr<SampleSource> OpenHypersim(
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
  const auto trajectories = std::make_shared<const std::vector<Trajectory>>(
      std::move(enumeration.trajectories));

  // (scene, camera) -> trajectory.
  std::map<std::pair<std::string, std::string>, size_t> trajectory_index;
  for (size_t t = 0; t < trajectories->size(); ++t) {
    trajectory_index[{(*trajectories)[t].scene, (*trajectories)[t].camera}] = t;
  }
  // Planned rejects first: unreadable trajectories, then per trajectory its
  // pairs and its dropped views.
  std::vector<HypersimEntry> entries;
  AppendPlanningRejects(entries, std::move(enumeration.rejects));
  if (given_pairs != nullptr) {
    for (const HypersimPair& pair : *given_pairs) {
      // A pair of an unreadable trajectory: its reject stands for it.
      if (enumeration.rejected.count({pair.scene, pair.camera}) > 0) continue;
      AppendPairEntries(
          options.root, *trajectories, trajectory_index, pair, entries);
    }
  }
  for (TrajectorySelection& selection : selections) {
    for (const HypersimPair& pair : selection.pairs) {
      AppendPairEntries(
          options.root, *trajectories, trajectory_index, pair, entries);
    }
    AppendPlanningRejects(entries, std::move(selection.rejects));
  }
  ApplyLimit(entries, options.limit);

  const PairSelectionOptions& p = hypersim.pairs;
  nlohmann::json byte_options = {
      {"tasks", {"posed"}},
      {"split", options.split.empty() ? "all" : options.split},
      {"camera", options.camera.empty() ? "all" : options.camera},
      {"split_file",
       enumeration.split_file.empty()
           ? std::string("none")
           : enumeration.split_file.filename().generic_string()},
      {"camera_parameters",
       enumeration.camera_parameters.filename().generic_string()},
      {"occlusion_threshold", hypersim.occlusion_threshold},
      {"pairs",
       given_pairs == nullptr ? SelectionJson(p)
                              : nlohmann::json("pairs file")},
      {"limit", options.limit},
  };
  return std::make_unique<HypersimSource>(std::move(entries),
                                          std::move(byte_options),
                                          trajectories,
                                          hypersim.occlusion_threshold);
}

HypersimFrame ReadHypersimFrame(const fs::path& root,
                                const std::string& scene,
                                const std::string& camera,
                                int frame,
                                const HypersimOptions& hypersim) {
  const fs::path parameters = hypersim.camera_parameters.empty()
                                  ? root / kCameraParametersName
                                  : hypersim.camera_parameters;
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

namespace {

// Pairs chosen by covisibility, or exactly those of --pairs-file.
class HypersimDatasetReader : public Reader {
 public:
  using Reader::Reader;

 protected:
  std::unique_ptr<SampleSource> Plan(
      const ReaderOptions& options) const override {
    const nlohmann::json& declared = options.declared;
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
    if (!declared.contains("pairs_file")) {
      return OpenHypersim(options, hypersim);
    }
    const std::vector<HypersimPair> listed =
        ReadHypersimPairs(declared.at("pairs_file").get<std::string>());
    return OpenHypersim(options, hypersim, &listed);
  }
};

}  // namespace

const Reader& HypersimReader() {
  using Kind = ReaderOptionSpec::Kind;
  const HypersimOptions defaults;
  const PairSelectionOptions& pairs = defaults.pairs;
  static const HypersimDatasetReader reader(ReaderSpec{
      .name = "hypersim",
      .display_name = "Hypersim",
      .role = DatasetRole::kTraining,
      .tasks = {TaskKind::kPosed},
      .layout = "ai_VVV_NNN: distance depth HDF5 (float16), keyframe poses "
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
  });
  return reader;
}

}  // namespace panconvert
