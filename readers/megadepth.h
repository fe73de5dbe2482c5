#pragma once

// MegaDepth in the D2-Net undistorted layout: reader, SfM-overlap pair
// selection and synthetic generator (docs/datasets/megadepth.md).
//
//  <root>/Undistorted_SfM/<scene>/images/<name>.jpg
//  <root>/Undistorted_SfM/<scene>/sparse/{cameras,images,points3D}.bin
//        (COLMAP image_undistorter output) and/or
//  <root>/Undistorted_SfM/<scene>/sparse-txt/{cameras,images,points3D}.txt
//        (its model_converter text copy, what D2-Net reads)
//  <root>/phoenix/S6/zl548/MegaDepth_v1/<scene>/dense0/depths/<stem>.h5
//        (dataset "depth", float, planar z in SfM units, 0 = no depth)
//
// Undistorted_SfM is built from sparse/manhattan/0, whose MVS output is
// dense0 (mihaidusmanu/d2-net megadepth_utils/undistort_reconstructions.py,
// preprocess_scene.py), so only dense0 depth is paired with the model.

#include "core/camera.h"
#include "core/pose.h"
#include "core/progress.h"
#include "formats/colmap_model.h"
#include "readers/reader.h"

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace panconvert {

const Reader& MegaDepthReader();

// D2-Net treats depth files below this size as ordinal depth / foreground
// masks stored under the same names, not metric depth, and drops the image
// (preprocess_scene.py: `file_size < 100 * 1024`).
inline constexpr uint64_t kMegaDepthMinDepthFileBytes = 100 * 1024;
// Relative depth tolerance of the occlusion test for MVS depth (DKM / RoMa
// warp_kpts, peers.md §2).
inline constexpr double kMegaDepthOcclusionThreshold = 0.05;

// Pair selection by the D2-Net SfM overlap. D2-Net (current
// preprocess_scene.py) defines a directed score overlap(i, j) = |3D points
// observed in both i and j| / |3D points observed in i|; we select an
// unordered pair when min(overlap(i, j), overlap(j, i)) lies in
// [min_overlap, max_overlap] (so both directions qualify), best first, and
// emit both directions.
struct MegaDepthPairOptions {
  // LoFTR's training index spans 0.1..0.7 (scene_info_0.1_0.7); D2-Net
  // trains on [0.5, 1]; RoMa/DKM use min 0.01 and 0.35 (max 1).
  double min_overlap = 0.1;
  double max_overlap = 0.7;
  // Unordered pairs per image, best score first (0 = no cap). No peer caps
  // per image (they sample 100 pairs per scene per epoch); ours keeps the
  // corpus balanced over images.
  int max_pairs_per_image = 10;
};

// One scored unordered pair (index0 < index1 in the scene's usable images).
struct MegaDepthPair {
  std::string scene;
  std::string name0, name1;  // image names in the model
  uint32_t image_id0 = 0, image_id1 = 0;
  size_t index0 = 0, index1 = 0;  // into MegaDepthScene::images
  int64_t shared_points = 0;      // distinct 3D points seen in both
  int64_t points0 = 0, points1 = 0;
  double overlap_01 = 0.0;  // shared / points0 (D2-Net overlap_matrix[0, 1])
  double overlap_10 = 0.0;  // shared / points1
  double score = 0.0;       // min(overlap_01, overlap_10)
};

// A scene as the reader sees it: the model's usable images (pinhole camera,
// a depth file >= kMegaDepthMinDepthFileBytes), in model order.
struct MegaDepthImage {
  ColmapImage image;     // pose and observations from the model
  PinholeCamera camera;  // integer-centre convention
  std::filesystem::path image_path;
  std::filesystem::path depth_path;
};
struct MegaDepthScene {
  std::string name;
  std::filesystem::path model_dir;  // sparse/ (binary) or sparse-txt/
  bool binary_model = false;
  std::vector<MegaDepthImage> images;
  int64_t skipped_no_depth = 0;     // no .h5 beside the model's image
  int64_t skipped_small_depth = 0;  // .h5 < 100 KiB (ordinal / mask)
};

// Scenes under <root>/Undistorted_SfM that hold a model, sorted by name.
// Throws FileError naming the folder when there is none.
std::vector<std::string> ListMegaDepthScenes(const std::filesystem::path& root);

// Reads one scene's model (binary sparse/ preferred, else sparse-txt/) and
// applies the D2-Net image rule. Throws FileError naming the file on a bad
// model or a camera that is not PINHOLE / SIMPLE_PINHOLE.
MegaDepthScene ReadMegaDepthScene(const std::filesystem::path& root,
                                  const std::string& scene);

// Every unordered pair of `images` sharing at least one 3D point, scored as
// in MegaDepthPair, sorted by (index0, index1). Point ids are counted once
// per image (D2-Net keys a dict by point id).
std::vector<MegaDepthPair> ScoreD2NetOverlap(
    const std::vector<ColmapImage>& images);

// Keeps the pairs whose score is in range, best first (ties: lower index0,
// then index1), at most max_pairs_per_image per image; returns them sorted
// by (index0, index1). Deterministic.
std::vector<MegaDepthPair> SelectPairsByOverlap(
    const std::vector<MegaDepthPair>& scored,
    const MegaDepthPairOptions& options);

// The selected pairs of every scene under root (what `panconvert pairs
// megadepth` writes; the reader converts exactly these, both directions).
// `on_scene` is called after each scene; returning false stops the
// selection (ProgressCancelled).
std::vector<MegaDepthPair> MegaDepthPairs(
    const std::filesystem::path& root,
    const MegaDepthPairOptions& options = {},
    const ProgressCallback& on_scene = {});

// One pair of a pairs.jsonl written by `panconvert pairs megadepth`.
struct MegaDepthListedPair {
  std::string scene;
  std::string image0, image1;  // image names in the scene's model
  std::filesystem::path file;  // where it was read (for errors)
  int line = 0;
};

// Reads the pairs.jsonl `panconvert pairs megadepth` writes (one JSON object
// per line with string fields scene, image0, image1; other fields ignored).
// Throws FileError naming the file and line for a malformed line.
std::vector<MegaDepthListedPair> ReadMegaDepthPairsFile(
    const std::filesystem::path& path);

// cam1_from_cam0 = T1 T0^-1 from COLMAP's world-to-camera poses.
Rigid3d MegaDepthCam1FromCam0(const ColmapImage& image0,
                              const ColmapImage& image1);

}  // namespace panconvert
