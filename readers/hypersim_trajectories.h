#pragma once

// Hypersim's camera trajectories as the reader enumerates them under a root
// (readers/hypersim.h: layout, official split file, keyframe poses) and the
// pairs chosen on them by covisibility (core/pair_selection.h): what the
// reader converts and `panconvert pairs hypersim` lists.

#include "core/camera.h"
#include "core/pair_selection.h"
#include "core/pose.h"
#include "core/progress.h"
#include "readers/reader.h"

#include <filesystem>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

namespace panconvert {

// Hypersim-specific options beyond ReaderOptions: the reader's declared
// options (ReaderOptions::declared) as pair selection and the tools use them.
struct HypersimOptions {
  PairSelectionOptions pairs;
  // Relative tolerance of the per-pixel occlusion test against the target's
  // distance map (DESIGN.md §2: 0.01 for rendered depth).
  double occlusion_threshold = 0.01;
  // "" = <root>/metadata_camera_parameters.csv.
  std::filesystem::path camera_parameters;
};

// One chosen pair of one trajectory, with its scores.
struct HypersimPair {
  std::string scene;   // "ai_037_002"
  std::string camera;  // "cam_00"
  int frame0 = 0;      // Hypersim frame ids (frame.IIII), frame0 < frame1
  int frame1 = 0;
  ScoredPair score;   // frame0/frame1 there are positions in the trajectory
  std::string split;  // split_partition_name, or "unsplit"
};

// One camera trajectory of one scene, as enumerated.
struct HypersimTrajectory {
  std::string scene;
  std::string camera;
  std::filesystem::path scene_dir;
  HypersimCamera model;
  double meters_per_asset_unit = 1.0;
  std::vector<int> frames;          // enumerated frame ids, increasing
  std::vector<Rigid3d> poses;       // cam_from_world, OpenCV axes, metres
  std::vector<std::string> splits;  // per enumerated frame
  std::filesystem::path orientations, positions, scene_metadata;
};

struct HypersimEnumeration {
  std::vector<HypersimTrajectory> trajectories;
  // Trajectories whose scene metadata or keyframe poses cannot be read: one
  // planned reject each (their pairs cannot be known), in enumeration order.
  std::vector<PlannedSample> rejects;
  std::set<std::pair<std::string, std::string>> rejected;  // (scene, camera)
  std::filesystem::path camera_parameters;
  std::filesystem::path split_file;  // empty when absent
};

// What pair selection made of one trajectory: its pairs, and one planned
// reject per view whose depth could not be read.
struct HypersimTrajectorySelection {
  std::vector<HypersimPair> pairs;
  std::vector<PlannedSample> rejects;
};

// "ai_VVV_NNN" / "cam_XX".
bool IsHypersimSceneName(const std::string& name);
bool IsHypersimCameraName(const std::string& name);

// "IIII" of frame.IIII.
std::string HypersimFrameName(int frame);

// images/scene_<camera>_geometry_hdf5/frame.IIII.depth_meters.hdf5 and
// images/scene_<camera>_final_preview/frame.IIII.tonemap.jpg of a scene.
std::filesystem::path HypersimDepthPath(const std::filesystem::path& scene_dir,
                                        const std::string& camera,
                                        int frame);
std::filesystem::path HypersimImagePath(const std::filesystem::path& scene_dir,
                                        const std::string& camera,
                                        int frame);

// Keyframe poses of a camera: orientations (N, 3, 3) R_world_from_cam in
// OpenGL camera axes, positions (N, 3) camera centres in asset units.
// Returns cam_from_world in OpenCV axes with the world scaled to metres;
// rows with non-finite values are nullopt (not enumerated, as CUT3R drops
// them). Throws FileError naming the file.
std::vector<std::optional<Rigid3d>> ReadHypersimKeyframePoses(
    const std::filesystem::path& orientations,
    const std::filesystem::path& positions,
    double meters_per_asset_unit);

// The camera table: hypersim.camera_parameters, else
// <root>/metadata_camera_parameters.csv.
std::filesystem::path HypersimCameraParametersPath(
    const std::filesystem::path& root, const HypersimOptions& hypersim);

// --split-file, else the official split file under the root when present,
// else empty.
std::filesystem::path HypersimSplitFilePath(const ReaderOptions& options);

// The trajectories of `options` (camera, split and the official file's
// exclusions applied, from file names, the camera table, scene metadata and
// keyframe poses): a trajectory whose metadata or poses cannot be read
// becomes one planned reject. Throws FileError for a root without scenes or
// an unreadable camera table or split file, std::invalid_argument for a
// camera that is not cam_XX or bad pair options.
HypersimEnumeration EnumerateHypersimTrajectories(
    const ReaderOptions& options, const HypersimOptions& hypersim);

// Pair selection over every trajectory (in parallel over trajectories; the
// result order is the enumeration order). Reads every depth map once;
// `on_view` is called after each view; returning false stops the selection
// (ProgressCancelled).
std::vector<HypersimTrajectorySelection> SelectHypersimTrajectoryPairs(
    const std::filesystem::path& root,
    const HypersimEnumeration& enumeration,
    const HypersimOptions& hypersim,
    const ProgressCallback& on_view = {});

}  // namespace panconvert
