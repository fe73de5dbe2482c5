#pragma once

// Hypersim: reader of the native per-scene layout and its synthetic generator
// (docs/datasets/hypersim.md), and the pair list behind `panconvert pairs
// hypersim` (docs/pair_selection.md).
//
// Layout under --root (each ai_VVV_NNN folder as the per-scene ZIPs unpack):
//   metadata_camera_parameters.csv          (contrib/mikeroberts3000; required)
//   metadata_images_split_scene_v1.csv      (evermotion_dataset/analysis;
//                                            optional: split and exclusions)
//   ai_VVV_NNN/_detail/metadata_scene.csv   (meters_per_asset_unit)
//   ai_VVV_NNN/_detail/cam_XX/camera_keyframe_orientations.hdf5
//   ai_VVV_NNN/_detail/cam_XX/camera_keyframe_positions.hdf5
//   ai_VVV_NNN/images/scene_cam_XX_geometry_hdf5/frame.IIII.depth_meters.hdf5
//   ai_VVV_NNN/images/scene_cam_XX_final_preview/frame.IIII.tonemap.jpg
// Samples are posed pairs of one camera trajectory chosen by
// core/pair_selection.h, each in both directions.

#include "core/pair_selection.h"
#include "core/progress.h"
#include "readers/hypersim_trajectories.h"
#include "readers/reader.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <ostream>
#include <string>
#include <vector>

namespace panconvert {

const Reader& HypersimReader();

// One frame of one trajectory as the reader sees it (for tests and tools).
struct HypersimFrame {
  HypersimCamera camera;   // the scene's row of the camera parameters
  Rigid3d cam_from_world;  // OpenCV axes, world scaled to metres
  cv::Mat distance;        // CV_32FC1 depth_meters (NaN = no geometry)
  double meters_per_asset_unit = 1.0;
};

// Reads frame `frame` of `camera` in `scene` under `root` (paths as the
// reader uses them). Throws FileError naming the file.
HypersimFrame ReadHypersimFrame(const std::filesystem::path& root,
                                const std::string& scene,
                                const std::string& camera,
                                int frame,
                                const HypersimOptions& hypersim = {});

// Enumerates the scenes / cameras / frames of `options` (split, camera,
// exclusions as the reader does) and selects pairs per trajectory. Reads
// every enumerated depth map once (sampled for scoring; at most window + 1
// sampled maps held per trajectory). options.limit is ignored here. A view
// or trajectory whose file cannot be read is left out; when `dropped` is
// given, it receives one message per such view or trajectory, naming the
// file (the conversion records them as rejects). `on_view` is called after
// each view (frame) is scored; returning false stops the selection
// (ProgressCancelled).
std::vector<HypersimPair> SelectHypersimPairs(
    const ReaderOptions& options,
    const HypersimOptions& hypersim = {},
    std::vector<std::string>* dropped = nullptr,
    const ProgressCallback& on_view = {});

// One JSON object per pair: dataset, scene, camera, frame0, frame1, split,
// covisibility, covisibility_01, covisibility_10, rotation_degrees and
// baseline_m (docs/pair_selection.md).
nlohmann::json HypersimPairJson(const HypersimPair& pair);

// What `panconvert pairs hypersim --root DIR --out pairs.jsonl` writes: one
// line per selected pair (HypersimPairJson, keys sorted). Returns the number
// of pairs written.
size_t WriteHypersimPairs(const ReaderOptions& options,
                          const HypersimOptions& hypersim,
                          std::ostream& out);

// Reads a pairs.jsonl written by WriteHypersimPairs (scene, camera, frame0,
// frame1 and split of each line). Throws FileError naming the file and line.
std::vector<HypersimPair> ReadHypersimPairs(const std::filesystem::path& path);

}  // namespace panconvert
