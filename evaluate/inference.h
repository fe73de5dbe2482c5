#pragma once

// `panconvert infer`: reference inference on shards (DESIGN.md §6,
// docs/inference.md). Runs a matcher (evaluate/matcher.h) on every sample of a
// shard folder whose task it estimates (Matcher::Tasks()) and reports, per
// dataset and task kind, the paper's metrics against the stored ground truth;
// optionally writes the predictions as shards of the same format
// (pipeline/shard_pipeline.h), which verify, validate and show read like any
// other.
//
// What is compared with what (the shards store flow, not disparity or depth):
//  - every sample: flow EPE, Fl-all, 1/3/5 px outliers and 1 px accuracy of
//    the predicted flow against the GT flow;
//  - stereo samples: disparity EPE, D1, bad 1/2/3 of d = -u (meta "reference"
//    "left") or d = +u ("right") of prediction and GT;
//  - posed samples with K0, K1 (or Hypersim's projective camera) and T_10:
//    depth AbsRel, SqRel, RMSE, RMSE log, delta of FlowPoseToDepth(predicted
//    flow) against FlowPoseToDepth(GT flow) with the same cameras and pose
//    (the GT depth is the one the GT flow triangulates: the shards do not
//    store depth), and the relative pose from forward-backward consistent
//    sparse matches of the prediction (the backward flow is the matcher run
//    on the swapped images, i.e. the prediction of the reverse sample) against
//    T_10, as pose AUC@5/10/20.
// Every metric is taken on the pixels where the GT is valid and the
// prediction is defined; `density` says which fraction of the GT pixels that
// is (SGBM leaves holes; DIS and ONNX are dense). Metrics are pixel-weighted
// over each group (core/metrics.h), pose AUC is over the group's pairs.

#include "core/depth_flow.h"
#include "core/metrics.h"
#include "core/relative_pose.h"
#include "core/sparse_matches.h"
#include "evaluate/matcher.h"
#include "formats/shard_sample.h"
#include "pipeline/shard_pipeline.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace panconvert {

struct InferenceOptions {
  // Take the first `limit` samples of each (dataset, task), in the store's
  // key order (0 = all).
  uint64_t limit = 0;
  int threads = 0;  // 0 = all cores
  // Used instead of the main matcher for stereo samples whose meta says
  // "reference": "right" (SGBM must know the side); null = the main matcher.
  const Matcher* right_reference_matcher = nullptr;
  // SHA-256 of the ONNX model, recorded in the report and predictions.
  std::string model_sha256;
  // When set, the predictions are written there as shards (prefix "pred").
  std::filesystem::path out_dir;
  // Replace another conversion's output in out_dir (PipelineOptions::
  // take_over); files panconvert did not write are never replaced.
  bool replace_output = false;
  DepthMetricsOptions depth;
  FlowToDepthOptions flow_to_depth;
  SparseMatchOptions sparse_matches;
  RelativePoseOptions relative_pose;
  // After each evaluated sample (rejected = could not be evaluated; with
  // out_dir, the shard pipeline's progress); returning false stops the run
  // (ProgressCancelled; the pipeline removes its temporary files).
  ProgressCallback progress;
  // Empty when valid, else the first problem naming the field.
  std::string Check() const;
};

// One evaluated sample.
struct SampleInference {
  std::string key;
  std::string dataset;
  std::string task;
  std::string error;      // set when the sample could not be evaluated
  int64_t gt_pixels = 0;  // GT-valid pixels
  FlowMetricsAccumulator flow;
  DisparityMetricsAccumulator disparity;  // stereo samples
  DepthMetricsAccumulator depth;          // posed samples with geometry
  bool has_geometry = false;              // posed: cameras and T_10 were usable
  // Posed: max(rotation, translation) error in degrees; +inf when the pose
  // could not be estimated; NaN when T_10 has no translation (undefined).
  double pose_error_deg = std::numeric_limits<double>::quiet_NaN();
  int pose_matches = 0;
};

// Metrics of one (dataset, task) group.
struct GroupInference {
  std::string dataset;
  std::string task;
  uint64_t samples = 0;   // samples of the group that were attempted
  uint64_t errors = 0;    // of those, not evaluated (see the sample errors)
  int64_t gt_pixels = 0;  // GT-valid pixels of the evaluated samples
  double density = std::numeric_limits<double>::quiet_NaN();  // evaluated / gt
  FlowMetrics flow;
  std::optional<DisparityMetrics> disparity;  // stereo groups
  std::optional<DepthMetrics> depth;          // posed groups
  std::optional<PoseAucMetrics> pose;         // posed groups
  uint64_t pose_failures = 0;     // pairs whose pose could not be estimated
  uint64_t pose_undefined = 0;    // pairs with zero GT translation (left out)
  uint64_t without_geometry = 0;  // posed samples lacking K0 / K1 / T_10
};

// Samples of a task the matcher does not estimate (Matcher::Tasks()): taken
// by the selection, never matched, never given metrics.
struct NotApplicableGroup {
  std::string dataset;
  std::string task;
  uint64_t samples = 0;
};

struct InferenceReport {
  std::filesystem::path path;
  std::string matcher;                   // "dis", "sgbm", "onnx"
  std::string model_sha256;              // onnx only
  MatcherTasks estimates;                // the matcher's tasks
  std::vector<GroupInference> groups;    // sorted by dataset, then task
  std::vector<SampleInference> samples;  // in the store's key order
  std::vector<NotApplicableGroup> not_applicable;  // sorted like groups
  std::optional<PipelineSummary> predictions;      // when out_dir was set
  double seconds = 0.0;
  uint64_t errors() const;
  // Samples evaluated (matched and compared): samples minus errors.
  uint64_t evaluated() const;
  uint64_t not_applicable_samples() const;
  // Empty when a sample was evaluated, else why none was (no sample in the
  // store, every sample of a task the matcher does not estimate, every
  // sample unreadable), for the exit-2 message.
  std::string NothingEvaluatedReason() const;
  // {"path", "matcher", "model_sha256", "estimates": [tasks], "samples",
  // "evaluated", "groups": [...], "not_applicable": [{dataset, task,
  // samples}], "errors": [{key, error}], "per_sample": [{key, dataset, task,
  // pixels, epe, fl_all, disparity_epe / d1 (stereo), abs_rel /
  // pose_error_deg / pose_failed / pose_matches (posed)}], "predictions"?,
  // "seconds"}; NaN and infinity as null.
  nlohmann::json ToJson() const;
  // One block of lines per group, then the not-applicable samples.
  std::string Text() const;
};

// Evaluates the shard folder (index.json, a folder holding one, or one shard
// file) at `path`. Images of two sizes (MegaDepth) are both extended on the
// right and bottom by edge replication to a common size before matching
// (which moves no pixel) and the prediction is cropped to img0's grid. A
// sample that cannot be read or matched is recorded with its error and left
// out of the metrics. Samples of tasks the matcher does not estimate
// (Matcher::Tasks()) are counted in `not_applicable` and neither matched nor
// written to out_dir. Throws std::invalid_argument for bad options,
// FileError when the store is unreadable, IoError when predictions cannot be
// written.
InferenceReport EvaluateShards(const std::filesystem::path& path,
                               const Matcher& matcher,
                               const InferenceOptions& options = {});

// The camera of view 0 or 1 from a sample's KEY.json: "camera_model"
// "hypersim_projective" with "M_cam_from_uv" and size0 / size1, else a pinhole
// from "K0" / "K1" and size0 / size1. nullopt when the fields are absent;
// std::invalid_argument when present but malformed.
std::optional<Camera> CameraFromSampleMeta(const nlohmann::json& meta,
                                           int view);
// T_10 (cam1_from_cam0) from KEY.json; nullopt when absent,
// std::invalid_argument when malformed.
std::optional<Rigid3d> PoseFromSampleMeta(const nlohmann::json& meta);

}  // namespace panconvert
