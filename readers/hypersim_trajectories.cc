#include "readers/hypersim_trajectories.h"

#include "formats/file_error.h"
#include "formats/hdf5_dataset.h"
#include "formats/hypersim_csv.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <system_error>
#include <tuple>
#include <vector>

namespace panconvert {

namespace fs = std::filesystem;

namespace {

constexpr std::string_view kCameraParametersName =
    "metadata_camera_parameters.csv";
constexpr std::string_view kSplitFileName =
    "metadata_images_split_scene_v1.csv";
constexpr std::string_view kDepthSuffix = ".depth_meters.hdf5";

constexpr std::string_view kSplits[] = {"train", "val", "test"};

}  // namespace

namespace {

bool AllDigits(std::string_view text) {
  return !text.empty() && std::all_of(text.begin(), text.end(), [](char c) {
    return std::isdigit(static_cast<unsigned char>(c)) != 0;
  });
}

}  // namespace

// "ai_VVV_NNN".
bool IsHypersimSceneName(const std::string& name) {
  return name.size() == 10 && name.compare(0, 3, "ai_") == 0 &&
         AllDigits(std::string_view(name).substr(3, 3)) && name[6] == '_' &&
         AllDigits(std::string_view(name).substr(7, 3));
}

// "cam_XX".
bool IsHypersimCameraName(const std::string& name) {
  return name.size() == 6 && name.compare(0, 4, "cam_") == 0 &&
         AllDigits(std::string_view(name).substr(4));
}

namespace {

// "frame.IIII.depth_meters.hdf5" -> IIII, else -1.
int DepthFrameId(const std::string& name) {
  if (name.size() != 6 + 4 + kDepthSuffix.size()) return -1;
  if (name.compare(0, 6, "frame.") != 0) return -1;
  if (name.compare(10, kDepthSuffix.size(), kDepthSuffix) != 0) return -1;
  const std::string digits = name.substr(6, 4);
  return AllDigits(digits) ? std::stoi(digits) : -1;
}

}  // namespace

std::string HypersimFrameName(int frame) {
  char text[16];
  std::snprintf(text, sizeof(text), "%04d", frame);
  return text;
}

fs::path HypersimDepthPath(const fs::path& scene_dir,
                           const std::string& camera,
                           int frame) {
  return scene_dir / "images" / ("scene_" + camera + "_geometry_hdf5") /
         ("frame." + HypersimFrameName(frame) + std::string(kDepthSuffix));
}

fs::path HypersimImagePath(const fs::path& scene_dir,
                           const std::string& camera,
                           int frame) {
  return scene_dir / "images" / ("scene_" + camera + "_final_preview") /
         ("frame." + HypersimFrameName(frame) + ".tonemap.jpg");
}

namespace {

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

}  // namespace

// Keyframe poses of a camera: orientations (N, 3, 3) R_world_from_cam in
// OpenGL camera axes, positions (N, 3) camera centres in asset units.
// Returns cam_from_world in OpenCV axes with the world scaled to metres;
// rows with non-finite values are nullopt (not enumerated, as CUT3R drops
// them).
std::vector<std::optional<Rigid3d>> ReadHypersimKeyframePoses(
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

namespace {

// The planned reject of a trajectory that cannot be read (`error` names the
// file): it stands for every posed pair of the trajectory.
PlannedSample TrajectoryReject(const fs::path& root,
                               const HypersimTrajectory& trajectory,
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
                     HypersimTrajectory& trajectory) {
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
                         HypersimTrajectory& trajectory) {
  const std::vector<std::optional<Rigid3d>> poses =
      ReadHypersimKeyframePoses(trajectory.orientations,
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
                  HypersimDepthPath(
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
                          const HypersimTrajectory& trajectory,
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
                   HypersimEnumeration& out) {
  const fs::path detail = camera_dir.parent_path();
  HypersimTrajectory trajectory;
  trajectory.scene_dir = detail.parent_path();
  trajectory.scene = trajectory.scene_dir.filename().string();
  trajectory.camera = camera_dir.filename().string();
  trajectory.scene_metadata = detail / "metadata_scene.csv";
  trajectory.orientations = camera_dir / "camera_keyframe_orientations.hdf5";
  trajectory.positions = camera_dir / "camera_keyframe_positions.hdf5";
  const fs::path depth_dir = trajectory.scene_dir / "images" /
                             ("scene_" + trajectory.camera + "_geometry_hdf5");
  if (!IsDirectory(depth_dir)) return;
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

}  // namespace

// The camera table: the declared camera_parameters, else the root's.
fs::path HypersimCameraParametersPath(const fs::path& root,
                                      const HypersimOptions& hypersim) {
  return hypersim.camera_parameters.empty() ? root / kCameraParametersName
                                            : hypersim.camera_parameters;
}

// --split-file, else the official split file under the root when present,
// else empty.
fs::path HypersimSplitFilePath(const ReaderOptions& options) {
  if (options.split_file.empty() &&
      IsRegularFile(options.root / kSplitFileName)) {
    return options.root / kSplitFileName;
  }
  return options.split_file;
}

HypersimEnumeration EnumerateHypersimTrajectories(
    const ReaderOptions& options, const HypersimOptions& hypersim) {
  if (!options.camera.empty() && !IsHypersimCameraName(options.camera)) {
    throw std::invalid_argument("unknown --camera '" + options.camera +
                                "' for hypersim (accepted: cam_XX, e.g. "
                                "cam_00)");
  }
  hypersim.pairs.Check();

  HypersimEnumeration out;
  const std::vector<fs::path> scenes =
      ListDirectory(options.root, [&](const std::string& name) {
        return IsHypersimSceneName(name) && IsDirectory(options.root / name);
      });
  if (scenes.empty()) {
    throw FileError(options.root,
                    "holds no ai_VVV_NNN scene folder (Hypersim layout)");
  }
  out.camera_parameters = HypersimCameraParametersPath(options.root, hypersim);
  if (!IsRegularFile(out.camera_parameters)) {
    throw FileError(out.camera_parameters,
                    "not found: Hypersim's per-scene cameras "
                    "(contrib/mikeroberts3000/metadata_camera_parameters.csv) "
                    "are required; a fixed pinhole is wrong for tilt-shift "
                    "scenes");
  }
  // The camera table and the split file serve every scene: without them
  // nothing can be enumerated, so their errors end the run.
  const auto cameras = ReadHypersimCameraParameters(out.camera_parameters);

  const fs::path split_path = HypersimSplitFilePath(options);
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
    if (IsDirectory(detail)) {
      camera_dirs = ListDirectory(detail, [&](const std::string& name) {
        return IsHypersimCameraName(name) && IsDirectory(detail / name) &&
               (options.camera.empty() || name == options.camera);
      });
    }
    for (const fs::path& camera_dir : camera_dirs) {
      AddTrajectory(options, cameras, split_table, camera_dir, out);
    }
  }
  return out;
}

// Pair selection over every trajectory (in parallel over trajectories; the
// result order is the enumeration order).
std::vector<HypersimTrajectorySelection> SelectHypersimTrajectoryPairs(
    const fs::path& root,
    const HypersimEnumeration& enumeration,
    const HypersimOptions& hypersim,
    const ProgressCallback& on_view) {
  std::vector<HypersimTrajectorySelection> per_trajectory(
      enumeration.trajectories.size());
  uint64_t views = 0;
  for (const HypersimTrajectory& trajectory : enumeration.trajectories)
    views += trajectory.frames.size();
  ProgressCounter progress(on_view, views);
  tbb::parallel_for(size_t{0}, enumeration.trajectories.size(), [&](size_t t) {
    const HypersimTrajectory& trajectory = enumeration.trajectories[t];
    std::atomic<uint64_t> loaded{0};  // views are read in parallel
    auto depth_path = [&](int k) {
      return HypersimDepthPath(trajectory.scene_dir,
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
          return HypersimFrameName(trajectory.frames[static_cast<size_t>(k)]);
        },
        hypersim.pairs.window);
  });
  progress.ThrowIfStopped();
  return per_trajectory;
}

}  // namespace panconvert
