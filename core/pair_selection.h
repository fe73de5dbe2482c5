#pragma once

// Pair selection among the posed views of a sequence
// (docs/pair_selection.md).
//
// Candidates are the pairs (i, j), i < j <= i + window, of one sequence. Each
// is scored by covisibility: the fraction of the valid depth samples of one
// view whose 3D point reprojects in front of and into the other view and
// passes the depth test against the other view's depth. The score of a pair
// is the smaller of its two directions, since both directions become samples.
// Scores come from depth sampled on a regular grid (every `sample_stride`-th
// pixel), and only the views of the current window are held, so memory is
// bounded by 2 (window + 1) sampled depth maps whatever the sequence length,
// and time by frames * window * (W / stride) * (H / stride) reprojections.
// Views are loaded a batch at a time and candidates scored in parallel (TBB),
// so load_view must be safe to call from several threads at once.
//
// Selection is deterministic: a pair is kept when its rotation angle, its
// baseline and its covisibility pass the options; each frame then keeps at
// most `pairs_per_frame` pairs starting at it, the lowest covisibility
// (largest parallax) first, ties broken by the nearer partner.

#include "core/camera.h"
#include "core/pose.h"
#include "core/types.h"

#include <functional>
#include <vector>

namespace panconvert {

struct PairSelectionOptions {
  // Candidates: j - i in [1, window] (DESIGN.md §5: 10).
  int window = 10;
  // Kept when min_covisibility <= score <= max_covisibility (DESIGN.md §5:
  // [0.4, 0.95]; peers.md: CroCo >= 0.5, MapAnything 0.25, RoMa 0.01 / 0.35
  // sets, SuperGlue ScanNet [0.4, 0.8]). The upper bound drops near-duplicate
  // views whose flow is almost zero.
  double min_covisibility = 0.4;
  double max_covisibility = 0.95;
  // Largest rotation angle of cam1_from_cam0, degrees (180 = no limit).
  double max_rotation_degrees = 180.0;
  // Smallest distance between the two optical centres, in pose units
  // (0 = no limit).
  double min_baseline = 0.0;
  // At most this many kept pairs start at each frame (DESIGN.md §5: 2).
  int pairs_per_frame = 2;
  // Depth test of the covisibility score: a sample passes when the nearest
  // (in value) of the up to four valid target samples around its projection
  // is within this relative tolerance of the predicted depth. Looser than the
  // per-pixel occlusion test (0.01) because the target grid is coarse: a
  // slanted surface changes depth between samples.
  double depth_tolerance = 0.05;
  // Depth is sampled every `sample_stride` pixels in x and y (1024x768 ->
  // 128x96 at the default 8).
  int sample_stride = 8;

  // Throws std::invalid_argument naming the first bad field.
  void Check() const;
};

// One posed view: camera, pose and its full-resolution depth map (CV_32F,
// CV_64F or CV_16F; not finite or <= 0 = no depth). Translations and depth
// share one unit.
struct PosedView {
  Camera camera;
  Rigid3d cam_from_world;
  cv::Mat depth;
  DepthKind kind = DepthKind::kPlanarZ;
};

// A view reduced to what scoring needs: the depth samples at the full-image
// pixels (x, y) = (offset + stride * c, offset + stride * r), offset =
// stride / 2 (integer division), kept as float32 (0 = no depth).
struct SampledView {
  Camera camera;
  Rigid3d cam_from_world;
  DepthKind kind = DepthKind::kPlanarZ;
  int stride = 1;
  int offset = 0;
  cv::Mat samples;  // CV_32FC1, ceil((W - offset) / stride) columns
  // Per sample, the camera ray through its pixel and the ray's scale (its z
  // for planar depth, its length for ray distance), CV_64FC4 of samples'
  // size: a view is scored against up to 2 window others, so these are
  // computed once here rather than in every Covisibility call.
  cv::Mat rays;
};

// Throws std::invalid_argument when the depth is not camera-sized or not a
// one-channel float map, or when the stride is < 1. An empty depth map gives
// a view without samples (a view whose depth could not be read).
SampledView SampleView(const PosedView& view, int stride);

// Fraction of the valid samples of `source` whose point lands in front of and
// in view of `target` and passes the depth test (see depth_tolerance). 0 when
// `source` has no valid sample.
double Covisibility(const SampledView& source,
                    const SampledView& target,
                    double depth_tolerance);

struct ScoredPair {
  int frame0 = 0;  // index in the sequence, frame0 < frame1
  int frame1 = 0;
  double covisibility = 0.0;     // min(covisibility_01, covisibility_10)
  double covisibility_01 = 0.0;  // samples of frame0 seen in frame1
  double covisibility_10 = 0.0;
  double rotation_degrees = 0.0;  // angle of cam1_from_cam0
  double baseline = 0.0;          // distance of the optical centres
  bool selected = false;
};

// Rotation angle of a rotation matrix, degrees, in [0, 180].
double RotationAngleDegrees(const Matrix3d& rotation);

// Scores every candidate of a sequence of `num_frames` views, in the order
// (0, 1), (0, 2), ..., (1, 2), ..., and marks the selected ones. `load_view`
// is called once per frame, in increasing order; at most window + 1 sampled
// views are held at a time. The rotation and baseline gates are applied
// before scoring, so candidates they reject cost no reprojection (their
// covisibility is left at 0). A view that `load_view` returns with an empty
// depth map takes no part: no candidate with it is scored or selected (the
// readers' SelectPosedPairsOfReadableViews drops unreadable views so).
// Exceptions from `load_view` propagate.
std::vector<ScoredPair> ScorePosedPairs(
    int num_frames,
    const std::function<PosedView(int frame)>& load_view,
    const PairSelectionOptions& options = {});

// The selected pairs of ScorePosedPairs, in the same order.
std::vector<ScoredPair> SelectPosedPairs(
    int num_frames,
    const std::function<PosedView(int frame)>& load_view,
    const PairSelectionOptions& options = {});

}  // namespace panconvert
