#pragma once

// What the readers of posed pairs (depth maps + camera poses -> flow by
// reprojection) share, so that each states only its layout and its units:
// choosing the pairs of one sequence of views and planning both directions
// of each, and reprojecting one pair with the metadata every posed sample
// records.

#include "core/camera.h"
#include "core/pose.h"
#include "readers/reader.h"

#include <filesystem>
#include <functional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace panconvert {

// How a reader's posed pairs are reprojected and described (a reader
// states its rule once: {kind, threshold, valid rule, depth unit, pose unit}).
struct PosedFlowRule {
  DepthKind depth_kind = DepthKind::kPlanarZ;
  double occlusion_threshold = 0.01;  // DepthToFlowOptions
  std::string_view valid_rule;
  std::string_view depth_unit;  // meta "depth_unit"
  std::string_view pose_unit;   // meta "pose_unit"; "" = not recorded
};

// img0's and img1's cameras and the relative pose of a posed pair.
struct PosedPairCameras {
  Camera camera0;
  Camera camera1;
  Rigid3d cam1_from_cam0;
};

// parts.flow = DepthPoseToFlow of the pair (depth1 as the occlusion test's
// target depth, the rule's depth kind and threshold), parts.valid_rule, and
// the meta T_10, depth_kind, depth_unit, pose_unit and occlusion_threshold.
// parts.flow_final is set where FinalizeFlowField could not change the flow
// (img1 at most twice img0's larger side).
void ReprojectPosedPair(const PosedPairCameras& cameras,
                        const cv::Mat& depth0,
                        const cv::Mat& depth1,
                        const PosedFlowRule& rule,
                        SampleParts& parts);

// One sequence of views (one camera of a trajectory or video) whose posed
// pairs SelectPosedPairsOfReadableViews chooses.
struct PosedSequence {
  int num_views = 0;
  // Reads view i for pair selection; a FileError drops the view.
  std::function<PosedView(int view)> load_view;
  // The view's frame as keys name it ("0042").
  std::function<std::string(int view)> view_name;
  // Keys are MakeSampleKey(key_prefix + view_name(view0) + "_" +
  // view_name(view1)): "tartanair_<env>_<split>_<traj>_posed_".
  std::string key_prefix;
  std::filesystem::path root;  // source paths of rejects are relative to it
  // Task, group and estimated bytes of the dropped views' rejects.
  PlannedSample reject_base;
};

// One direction of a selected pair: its views, key, reverse key (the other
// direction) and the pair's covisibility.
struct PosedDirection {
  int view0 = 0;
  int view1 = 0;
  std::string key;
  std::string reverse_key;
  double covisibility = 0.0;
};

// Both directions of every pair of `selection`, in its order, a -> b first.
std::vector<PosedDirection> PosedDirections(const PosedPairSelection& selection,
                                            const PosedSequence& sequence);

// Selects the pairs of `sequence`; appends make_entry(view0, view1) for both
// directions of each, with the direction's key (planned.key), reverse_key
// and covisibility set, then one planned reject per dropped view
// (DroppedViewRejects).
template <typename Entry, typename MakeEntry>
void AppendPosedPairEntries(const PosedSequence& sequence,
                            const MakeEntry& make_entry,
                            std::vector<Entry>& entries) {
  const PosedPairSelection selection =
      SelectPosedPairsOfReadableViews(sequence.num_views, sequence.load_view);
  for (const PosedDirection& d : PosedDirections(selection, sequence)) {
    Entry e = make_entry(d.view0, d.view1);
    e.covisibility = d.covisibility;
    e.planned.key = d.key;
    e.reverse_key = d.reverse_key;
    entries.push_back(std::move(e));
  }
  AppendPlanningRejects(entries,
                        DroppedViewRejects(selection,
                                           sequence.reject_base,
                                           sequence.root,
                                           sequence.key_prefix,
                                           sequence.num_views,
                                           sequence.view_name));
}

}  // namespace panconvert
