#pragma once

// MegaDepth scene-info indices as LoFTR and its successors (LightGlue, DKM,
// RoMa training) ship them: one file per scene and overlap bin,
// scene_info_0.1_0.7/<scene>_<a>_<b>.npz, scene_info_val_1500/...,
// megadepth_test_1500_scene_info/<scene>_0.1_0.3.npz. The container is a
// raw pickle of a dict despite the suffix (LoFTR's files) or a real numpy
// .npz of the same arrays; both are read with the strict readers of
// formats/pickle.h and formats/npz.h. Keys (docs/datasets/megadepth.md):
//   image_paths  object array: 'Undistorted_SfM/<scene>/images/<name>' or None
//   depth_paths  object array: 'phoenix/S6/zl548/MegaDepth_v1/<scene>/dense0/
//                depths/<stem>.h5' or None
//   intrinsics   object array of 3x3 K (COLMAP's pixel-centre convention)
//   poses        object array of 4x4 world-to-camera matrices
//   pair_infos   list of ((i, j), overlap score, central matches)
// Paths are relative to the MegaDepth root (LoFTR: osp.join(root_dir,
// path)).

#include "core/camera.h"
#include "core/pose.h"

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace panconvert {

struct MegaDepthIndexImage {
  std::string image_path;  // as stored, relative to the root
  std::string depth_path;
  std::string scene;     // <scene> of Undistorted_SfM/<scene>/images/
  std::string name;      // the image's path below images/
  PinholeCamera camera;  // integer-centre convention; width/height 0
  Rigid3d cam_from_world;
};

struct MegaDepthIndexPair {
  size_t index0 = 0, index1 = 0;  // into MegaDepthSceneInfo::images
  double score = 0.0;             // pair_infos' overlap score
};

struct MegaDepthSceneInfo {
  std::filesystem::path file;
  // One per index position; nullopt where image_paths holds None.
  std::vector<std::optional<MegaDepthIndexImage>> images;
  std::vector<MegaDepthIndexPair> pairs;  // in pair_infos order
};

// Reads one index file (either container). Throws FileError naming the file
// (and the entry) when it is not such an index: missing keys, lengths that
// differ, a pair naming an image without path, K or pose, a K that is not
// [fx 0 cx; 0 fy cy; 0 0 1], a pose that is not rigid, a path that is
// absolute, holds "..", or is not below Undistorted_SfM/<scene>/images/.
MegaDepthSceneInfo ReadMegaDepthSceneInfo(const std::filesystem::path& path);

// The index files of the folders directly under `root` whose name contains
// "scene_info" (LoFTR's scene_info_0.1_0.7, scene_info_val_1500,
// megadepth_test_1500_scene_info), sorted by path; files ending in .npz.
std::vector<std::filesystem::path> FindMegaDepthSceneInfoFiles(
    const std::filesystem::path& root);

}  // namespace panconvert
