#include "evaluate/inference.h"

#include "core/disparity.h"
#include "core/text.h"
#include "evaluate/report_fields.h"
#include "evaluate/validation.h"
#include "formats/file_error.h"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// Reads a rows x cols matrix of finite numbers from nested JSON arrays.
template <int Rows, int Cols>
Eigen::Matrix<double, Rows, Cols> MatrixField(const nlohmann::json& meta,
                                              const char* name) {
  const nlohmann::json& value = meta.at(name);
  if (!value.is_array() || value.size() != Rows) {
    throw std::invalid_argument(std::string(name) + " is not a " +
                                std::to_string(Rows) + "x" +
                                std::to_string(Cols) + " matrix");
  }
  Eigen::Matrix<double, Rows, Cols> m;
  for (int r = 0; r < Rows; ++r) {
    const nlohmann::json& row = value[static_cast<size_t>(r)];
    if (!row.is_array() || row.size() != Cols) {
      throw std::invalid_argument(std::string(name) + " row " +
                                  std::to_string(r) + " does not have " +
                                  std::to_string(Cols) + " numbers");
    }
    for (int c = 0; c < Cols; ++c) {
      const nlohmann::json& x = row[static_cast<size_t>(c)];
      if (!x.is_number() || !std::isfinite(x.get<double>())) {
        throw std::invalid_argument(std::string(name) +
                                    " holds a value that is not a finite "
                                    "number");
      }
      m(r, c) = x.get<double>();
    }
  }
  return m;
}

cv::Size SizeField(const nlohmann::json& meta, const char* name) {
  const nlohmann::json& value = meta.at(name);
  if (!value.is_array() || value.size() != 2 || !value[0].is_number_integer() ||
      !value[1].is_number_integer() || value[0].get<int64_t>() <= 0 ||
      value[1].get<int64_t>() <= 0 || value[0].get<int64_t>() > 1 << 20 ||
      value[1].get<int64_t>() > 1 << 20) {
    throw std::invalid_argument(std::string(name) +
                                " is not [W, H] with positive integers");
  }
  return cv::Size(value[0].get<int>(), value[1].get<int>());
}

// KEY.json augmentation.k (quarter turns of a materialised stereo
// augmentation, corpus/stereo_augmentation.h), 0 when absent.
int QuarterTurns(const nlohmann::json& meta) {
  if (!meta.contains("augmentation") || !meta["augmentation"].is_object())
    return 0;
  const nlohmann::json& record = meta["augmentation"];
  if (!record.contains("k")) return 0;
  if (!record["k"].is_number_integer())
    throw std::invalid_argument("augmentation.k is not an integer");
  return static_cast<int>(((record["k"].get<int64_t>() % 4) + 4) % 4);
}

// The matchers need two images of one size. Posed pairs may have two sizes
// (MegaDepth): both are then extended by edge replication to the larger width
// and height on the right and bottom, which moves no pixel (pixel (x, y) stays
// (x, y)), and the prediction is cropped back to img0's grid.
FlowField MatchOnCommonCanvas(const Matcher& matcher,
                              const cv::Mat& image0,
                              const cv::Mat& image1) {
  if (image0.size() == image1.size()) return matcher.Match(image0, image1);
  const int width = std::max(image0.cols, image1.cols);
  const int height = std::max(image0.rows, image1.rows);
  cv::Mat canvas0, canvas1;
  cv::copyMakeBorder(image0,
                     canvas0,
                     0,
                     height - image0.rows,
                     0,
                     width - image0.cols,
                     cv::BORDER_REPLICATE);
  cv::copyMakeBorder(image1,
                     canvas1,
                     0,
                     height - image1.rows,
                     0,
                     width - image1.cols,
                     cv::BORDER_REPLICATE);
  const FlowField full = matcher.Match(canvas0, canvas1);
  const cv::Rect grid(0, 0, image0.cols, image0.rows);
  return FlowField{full.flow(grid).clone(), full.valid(grid).clone()};
}

// The matcher for `sample` and, for a stereo sample, the reference view its
// disparity is measured in (the disparity sign depends on it).
const Matcher* ChooseMatcher(const Sample& sample,
                             const std::string& key,
                             const Matcher& matcher,
                             const InferenceOptions& options,
                             StereoReference* reference) {
  *reference = StereoReference::kLeft;
  if (StringField(sample.meta, "task", "") != "stereo") return &matcher;
  const std::string side = StringField(sample.meta, "reference", "");
  if (side == "right") {
    *reference = StereoReference::kRight;
    if (options.right_reference_matcher != nullptr)
      return options.right_reference_matcher;
  } else if (side != "left") {
    throw SampleError(
        "stereo sample without \"reference\": \"left\" or \"right\" in " + key +
        ".json (the disparity sign depends on it)");
  }
  return &matcher;
}

void AddDisparityMetrics(const Sample& sample,
                         const FlowField& predicted,
                         const cv::Mat& mask,
                         StereoReference reference,
                         SampleInference& result) {
  const FlowField& gt = sample.flow;
  // A quarter-turned augmented sample (KEY.json augmentation.k odd) carries
  // the disparity in v. Its sign then depends on the turn, but the metrics
  // use only |d_pred - d_gt| and |d_gt|, which the sign does not change.
  if (QuarterTurns(sample.meta) % 2 == 1) {
    cv::Mat predicted_v, gt_v;
    cv::extractChannel(predicted.flow, predicted_v, 1);
    cv::extractChannel(gt.flow, gt_v, 1);
    result.disparity.Add(predicted_v, gt_v, mask);
  } else {
    result.disparity.Add(FlowToDisparity(predicted.flow, reference),
                         FlowToDisparity(gt.flow, reference),
                         mask);
  }
}

// Depth from the predicted and the true flow with the sample's cameras and
// pose, and the relative pose from the matcher's sparse matches; nothing
// when the sample holds no geometry.
void AddPosedMetrics(const Sample& sample,
                     const DecodedPair& images,
                     const FlowField& predicted,
                     const Matcher& chosen,
                     const InferenceOptions& options,
                     SampleInference& result) {
  const std::optional<Camera> camera0 = CameraFromSampleMeta(sample.meta, 0);
  const std::optional<Camera> camera1 = CameraFromSampleMeta(sample.meta, 1);
  const std::optional<Rigid3d> pose = PoseFromSampleMeta(sample.meta);
  if (!camera0 || !camera1 || !pose) return;
  result.has_geometry = true;
  const FlowField& gt = sample.flow;
  const FlowToDepthResult gt_depth = FlowPoseToDepth(
      gt.flow, gt.valid, *camera0, *camera1, *pose, options.flow_to_depth);
  // An invalid predicted depth (0) where the prediction is defined is an
  // error of the prediction: the metrics clamp it to min_depth.
  const FlowToDepthResult predicted_depth =
      FlowPoseToDepth(predicted.flow,
                      predicted.valid,
                      *camera0,
                      *camera1,
                      *pose,
                      options.flow_to_depth);
  cv::Mat depth_mask;
  cv::bitwise_and(gt_depth.valid, predicted.valid, depth_mask);
  result.depth.Add(predicted_depth.depth, gt_depth.depth, depth_mask);

  // The reverse prediction: the matcher on the swapped images (what the
  // reverse sample, KEY.json reverse_key, holds as its images).
  const FlowField backward =
      MatchOnCommonCanvas(chosen, images.image1, images.image0);
  const SparseMatches matches =
      ExtractSparseMatches(predicted, backward, options.sparse_matches);
  result.pose_matches = static_cast<int>(matches.size());
  if (pose->translation.norm() == 0.0) {
    result.pose_error_deg = std::numeric_limits<double>::quiet_NaN();
  } else {
    const RelativePoseResult estimate = EstimateRelativePose(
        matches, *camera0, *camera1, options.relative_pose);
    result.pose_error_deg =
        estimate.success
            ? ComputeRelativePoseError(estimate.cam1_from_cam0, *pose).max_deg()
            : std::numeric_limits<double>::infinity();
  }
}

// The prediction as a sample: the images and meta of `sample` (moved from),
// the predicted flow, and which matcher made it.
void FillPrediction(Sample& sample,
                    FlowField predicted,
                    const Matcher& chosen,
                    const InferenceOptions& options,
                    Sample* prediction) {
  prediction->key = sample.key;
  prediction->image0 = std::move(sample.image0);
  prediction->image1 = std::move(sample.image1);
  prediction->image0_ext = sample.image0_ext;
  prediction->image1_ext = sample.image1_ext;
  // FlowField rule: invalid pixels hold (0, 0).
  predicted.flow.setTo(cv::Scalar(0, 0), predicted.valid == 0);
  prediction->flow = std::move(predicted);
  prediction->meta = std::move(sample.meta);
  prediction->meta["valid_rule"] = "where the matcher's prediction is defined";
  prediction->meta["prediction"] = {
      {"matcher", std::string(chosen.Name())},
      {"model_sha256",
       options.model_sha256.empty() ? nlohmann::json()
                                    : nlohmann::json(options.model_sha256)},
  };
}

// Evaluates one sample; fills *prediction when not null and the sample could
// be matched.
SampleInference EvaluateOne(const ShardSamples& store,
                            const std::string& key,
                            const Matcher& matcher,
                            const InferenceOptions& options,
                            Sample* prediction) {
  SampleInference result;
  result.key = key;
  result.depth = DepthMetricsAccumulator(options.depth);
  try {
    Sample sample = store.GetSample(key);
    result.dataset = StringField(sample.meta, "dataset", "unknown");
    result.task = StringField(sample.meta, "task", "");
    const DecodedPair images = DecodeSampleImages(sample);
    StereoReference reference = StereoReference::kLeft;
    const Matcher* chosen =
        ChooseMatcher(sample, key, matcher, options, &reference);

    FlowField predicted =
        MatchOnCommonCanvas(*chosen, images.image0, images.image1);
    const FlowField& gt = sample.flow;
    result.gt_pixels = cv::countNonZero(gt.valid);
    cv::Mat mask;
    cv::bitwise_and(gt.valid, predicted.valid, mask);
    result.flow.Add(predicted.flow, gt.flow, mask);
    if (result.task == "stereo") {
      AddDisparityMetrics(sample, predicted, mask, reference, result);
    }
    if (result.task == "posed") {
      AddPosedMetrics(sample, images, predicted, *chosen, options, result);
    }
    if (prediction != nullptr) {
      FillPrediction(
          sample, std::move(predicted), *chosen, options, prediction);
    }
  } catch (const FileError& e) {
    result.error = e.what();
  } catch (const SampleError& e) {
    result.error = e.what();
  } catch (const std::invalid_argument& e) {
    // Matchers and the geometry refuse malformed input this way.
    result.error = e.what();
  } catch (const nlohmann::json::exception& e) {
    result.error = key + ".json: " + e.what();
  }
  return result;
}

TaskKind TaskKindOf(const std::string& task) {
  if (task == "stereo") return TaskKind::kStereo;
  if (task == "posed") return TaskKind::kPosed;
  return TaskKind::kFlow;
}

// The predictions as a sample source: Convert(i) evaluates sample i, keeps its
// metrics in results[i] and returns the prediction.
class PredictionSource : public SampleSource {
 public:
  PredictionSource(const ShardSamples& store,
                   const std::vector<std::string>& keys,
                   const std::vector<nlohmann::json>& metas,
                   const Matcher& matcher,
                   const InferenceOptions& options,
                   std::vector<SampleInference>* results)
      : store_(store),
        keys_(keys),
        metas_(metas),
        matcher_(matcher),
        options_(options),
        results_(results) {}

  size_t NumSamples() const override { return keys_.size(); }
  PlannedSample Describe(size_t i) const override {
    PlannedSample planned;
    planned.key = keys_[i];
    planned.dataset = StringField(metas_[i], "dataset", "unknown");
    planned.task = TaskKindOf(StringField(metas_[i], "task", ""));
    planned.source_paths = {keys_[i]};
    return planned;
  }
  Sample Convert(size_t i) const override {
    Sample prediction;
    (*results_)[i] =
        EvaluateOne(store_, keys_[i], matcher_, options_, &prediction);
    if (!(*results_)[i].error.empty()) throw SampleError((*results_)[i].error);
    return prediction;
  }
  nlohmann::json ByteOptions() const override {
    return {{"matcher", std::string(matcher_.Name())},
            {"model_sha256", options_.model_sha256}};
  }

 private:
  const ShardSamples& store_;
  const std::vector<std::string>& keys_;
  const std::vector<nlohmann::json>& metas_;
  const Matcher& matcher_;
  const InferenceOptions& options_;
  std::vector<SampleInference>* results_;
};

std::string Percent(double fraction) {
  if (!std::isfinite(fraction)) return "-";
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.2f %%", 100.0 * fraction);
  return buffer;
}

std::string Number(double value, const char* format = "%.4f") {
  if (std::isnan(value)) return "-";
  if (std::isinf(value)) return "inf";
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), format, value);
  return buffer;
}

// The samples a run takes: the first `limit` of each (dataset, task) in the
// store's key order, split into those the matcher estimates and the
// not-applicable rest.
struct Selection {
  std::vector<std::string> keys;  // to evaluate, in key order
  std::vector<nlohmann::json> metas;
  std::vector<NotApplicableGroup> not_applicable;
};

Selection SelectSamples(const ShardSamples& store,
                        tbb::task_arena& arena,
                        const MatcherTasks& tasks,
                        uint64_t limit) {
  const std::vector<std::string>& all_keys = store.keys();
  // KEY.json of every key (cheap: one tar member each).
  std::vector<nlohmann::json> all_metas(all_keys.size());
  std::vector<uint8_t> readable(all_keys.size(), 1);
  arena.execute([&] {
    tbb::parallel_for(size_t{0}, all_keys.size(), [&](size_t i) {
      try {
        all_metas[i] = store.GetMeta(all_keys[i]);
      } catch (const FileError&) {
        // Recorded as this sample's error when it is evaluated.
        all_metas[i] = nlohmann::json::object();
        readable[i] = 0;
      }
    });
  });
  Selection selection;
  std::map<std::pair<std::string, std::string>, uint64_t> taken, skipped;
  for (size_t i = 0; i < all_keys.size(); ++i) {
    const std::pair<std::string, std::string> group(
        StringField(all_metas[i], "dataset", "unknown"),
        StringField(all_metas[i], "task", ""));
    if (limit > 0 && taken[group] >= limit) continue;
    ++taken[group];
    // A sample whose KEY.json does not read is evaluated, so that its error
    // is reported instead of hidden among the not-applicable ones.
    if (readable[i] != 0 && !tasks.Estimates(group.second)) {
      ++skipped[group];
      continue;
    }
    selection.keys.push_back(all_keys[i]);
    selection.metas.push_back(std::move(all_metas[i]));
  }
  for (const auto& [group, count] : skipped)
    selection.not_applicable.push_back({group.first, group.second, count});
  return selection;
}

// The metrics of each (dataset, task) group, summed in key order
// (deterministic sums).
std::vector<GroupInference> AggregateGroups(
    const std::vector<SampleInference>& samples,
    const DepthMetricsOptions& depth_options) {
  struct Accumulators {
    GroupInference group;
    FlowMetricsAccumulator flow;
    DisparityMetricsAccumulator disparity;
    DepthMetricsAccumulator depth;
    std::vector<double> pose_errors;
  };
  std::map<std::pair<std::string, std::string>, Accumulators> groups;
  std::vector<GroupInference> result;
  for (const SampleInference& s : samples) {
    auto [it, inserted] = groups.try_emplace({s.dataset, s.task});
    Accumulators& a = it->second;
    if (inserted) {
      a.group.dataset = s.dataset;
      a.group.task = s.task;
      a.depth = DepthMetricsAccumulator(depth_options);
    }
    ++a.group.samples;
    if (!s.error.empty()) {
      ++a.group.errors;
      continue;
    }
    a.group.gt_pixels += s.gt_pixels;
    a.flow.Merge(s.flow);
    a.disparity.Merge(s.disparity);
    if (s.task == "posed") {
      if (!s.has_geometry) {
        ++a.group.without_geometry;
        continue;
      }
      a.depth.Merge(s.depth);
      if (std::isnan(s.pose_error_deg)) {
        ++a.group.pose_undefined;
      } else {
        if (std::isinf(s.pose_error_deg)) ++a.group.pose_failures;
        a.pose_errors.push_back(s.pose_error_deg);
      }
    }
  }
  for (auto& [id, a] : groups) {
    GroupInference& g = a.group;
    g.flow = a.flow.Result();
    if (g.gt_pixels > 0)
      g.density = static_cast<double>(a.flow.count()) /
                  static_cast<double>(g.gt_pixels);
    if (g.task == "stereo") g.disparity = a.disparity.Result();
    if (g.task == "posed") {
      g.depth = a.depth.Result();
      g.pose = EvaluatePoseAuc(a.pose_errors);
    }
    result.push_back(std::move(g));
  }
  return result;
}

}  // namespace

std::string InferenceOptions::Check() const {
  if (threads < 0) return "threads must be >= 0";
  if (!(depth.min_depth > 0.0 && std::isfinite(depth.min_depth) &&
        depth.max_depth > depth.min_depth))
    return "depth range must satisfy 0 < min_depth < max_depth";
  return "";
}

std::optional<Camera> CameraFromSampleMeta(const nlohmann::json& meta,
                                           int view) {
  if (view != 0 && view != 1)
    throw std::invalid_argument("camera view must be 0 or 1");
  const char* size_name = view == 0 ? "size0" : "size1";
  if (!meta.is_object() || !meta.contains(size_name)) return std::nullopt;
  const std::string model = StringField(meta, "camera_model", "pinhole");
  const cv::Size size = SizeField(meta, size_name);
  if (model == "hypersim_projective") {
    if (!meta.contains("M_cam_from_uv")) return std::nullopt;
    HypersimCamera camera;
    camera.width = size.width;
    camera.height = size.height;
    camera.cam_from_uv = MatrixField<3, 3>(meta, "M_cam_from_uv");
    CheckCamera(camera);
    return camera;
  }
  if (model != "pinhole") {
    throw std::invalid_argument("camera_model \"" + model +
                                "\" is not pinhole or hypersim_projective");
  }
  const char* k_name = view == 0 ? "K0" : "K1";
  if (!meta.contains(k_name)) return std::nullopt;
  const Matrix3d k = MatrixField<3, 3>(meta, k_name);
  if (k(0, 1) != 0.0 || k(1, 0) != 0.0 || k(2, 0) != 0.0 || k(2, 1) != 0.0 ||
      k(2, 2) != 1.0) {
    throw std::invalid_argument(
        std::string(k_name) + " is not [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]");
  }
  const PinholeCamera camera = PinholeCamera::FromK(k, size.width, size.height);
  CheckCamera(camera);
  return camera;
}

std::optional<Rigid3d> PoseFromSampleMeta(const nlohmann::json& meta) {
  if (!meta.is_object() || !meta.contains("T_10")) return std::nullopt;
  return Rigid3d::FromMatrix(MatrixField<4, 4>(meta, "T_10"));
}

uint64_t InferenceReport::errors() const {
  uint64_t n = 0;
  for (const SampleInference& s : samples) n += s.error.empty() ? 0 : 1;
  return n;
}

uint64_t InferenceReport::evaluated() const {
  return samples.size() - errors();
}

uint64_t InferenceReport::not_applicable_samples() const {
  uint64_t n = 0;
  for (const NotApplicableGroup& g : not_applicable) n += g.samples;
  return n;
}

std::string InferenceReport::NothingEvaluatedReason() const {
  if (evaluated() > 0) return "";
  if (samples.empty() && not_applicable.empty())
    return path.string() + " holds no sample";
  if (samples.empty()) {
    std::string groups;
    for (const NotApplicableGroup& g : not_applicable) {
      groups += groups.empty() ? "" : ", ";
      groups += g.dataset + " / " + (g.task.empty() ? "?" : g.task) + " " +
                std::to_string(g.samples);
    }
    return "no sample of a task " + matcher + " estimates (" +
           estimates.ToString() + ") in " + path.string() + ": all " +
           std::to_string(not_applicable_samples()) +
           " samples are not applicable (" + groups + ")";
  }
  const SampleInference& first = samples.front();
  std::string reason = "none of the " + std::to_string(samples.size()) +
                       " samples of " + path.string() +
                       " could be read or matched (first: " + first.key + ": " +
                       first.error + ")";
  if (!not_applicable.empty()) {
    reason += "; " + std::to_string(not_applicable_samples()) +
              " more are of tasks " + matcher + " does not estimate";
  }
  return reason;
}

InferenceReport EvaluateShards(const fs::path& path,
                               const Matcher& matcher,
                               const InferenceOptions& options) {
  if (const std::string problem = options.Check(); !problem.empty())
    throw std::invalid_argument("infer: " + problem);
  const auto start = std::chrono::steady_clock::now();
  const ShardSamples store(path);
  tbb::task_arena arena(options.threads > 0 ? options.threads
                                            : tbb::task_arena::automatic);
  Selection selection =
      SelectSamples(store, arena, matcher.Tasks(), options.limit);
  const std::vector<std::string>& keys = selection.keys;
  const std::vector<nlohmann::json>& metas = selection.metas;

  InferenceReport report;
  report.path = path;
  report.matcher = std::string(matcher.Name());
  report.model_sha256 = options.model_sha256;
  report.estimates = matcher.Tasks();
  report.not_applicable = std::move(selection.not_applicable);
  report.samples.resize(keys.size());
  if (keys.empty()) {
    // Nothing to match: no prediction folder is started.
  } else if (options.out_dir.empty()) {
    ProgressCounter progress(options.progress, keys.size());
    arena.execute([&] {
      tbb::parallel_for(size_t{0}, keys.size(), [&](size_t i) {
        if (progress.Stopped()) return;
        report.samples[i] =
            EvaluateOne(store, keys[i], matcher, options, nullptr);
        progress.Advance(1, report.samples[i].error.empty() ? 0 : 1);
      });
    });
    progress.ThrowIfStopped();
  } else {
    const PredictionSource source(
        store, keys, metas, matcher, options, &report.samples);
    PipelineOptions pipeline;
    pipeline.out_dir = options.out_dir;
    pipeline.prefix = "pred";
    pipeline.threads = options.threads;
    pipeline.on_error = OnError::kSkip;
    // Every sample must be evaluated, so nothing is kept from an earlier run.
    pipeline.force = true;
    pipeline.take_over = options.replace_output;
    pipeline.progress = options.progress;
    report.predictions = RunShardPipeline(source, pipeline);
  }
  for (size_t i = 0; i < keys.size(); ++i) {
    SampleInference& s = report.samples[i];
    if (s.dataset.empty())
      s.dataset = StringField(metas[i], "dataset", "unknown");
    if (s.task.empty()) s.task = StringField(metas[i], "task", "");
  }

  report.groups = AggregateGroups(report.samples, options.depth);
  report.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  return report;
}

namespace {

nlohmann::json GroupJson(const GroupInference& g) {
  nlohmann::json j = {
      {"dataset", g.dataset},
      {"task", g.task},
      {"samples", g.samples},
      {"errors", g.errors},
      {"gt_pixels", g.gt_pixels},
      {"density", NumberOrNull(g.density)},
      {"flow",
       {{"pixels", g.flow.count},
        {"epe", NumberOrNull(g.flow.epe)},
        {"fl_all", NumberOrNull(g.flow.fl_all)},
        {"accuracy_1px", NumberOrNull(g.flow.accuracy_1px)},
        {"outlier_1px", NumberOrNull(g.flow.outlier_1px)},
        {"outlier_3px", NumberOrNull(g.flow.outlier_3px)},
        {"outlier_5px", NumberOrNull(g.flow.outlier_5px)}}},
  };
  if (g.disparity) {
    const DisparityMetrics& d = *g.disparity;
    j["disparity"] = {{"pixels", d.count},
                      {"epe", NumberOrNull(d.epe)},
                      {"d1", NumberOrNull(d.d1)},
                      {"bad_1", NumberOrNull(d.bad_1)},
                      {"bad_2", NumberOrNull(d.bad_2)},
                      {"bad_3", NumberOrNull(d.bad_3)}};
  }
  if (g.depth) {
    const DepthMetrics& d = *g.depth;
    j["depth"] = {{"pixels", d.count},
                  {"reference", "depth triangulated from the GT flow"},
                  {"abs_rel", NumberOrNull(d.abs_rel)},
                  {"sq_rel", NumberOrNull(d.sq_rel)},
                  {"rmse", NumberOrNull(d.rmse)},
                  {"rmse_log", NumberOrNull(d.rmse_log)},
                  {"delta_1", NumberOrNull(d.delta_1)},
                  {"delta_2", NumberOrNull(d.delta_2)},
                  {"delta_3", NumberOrNull(d.delta_3)}};
    j["without_geometry"] = g.without_geometry;
  }
  if (g.pose) {
    j["pose"] = {{"pairs", g.pose->count},
                 {"auc_5", NumberOrNull(g.pose->auc_5)},
                 {"auc_10", NumberOrNull(g.pose->auc_10)},
                 {"auc_20", NumberOrNull(g.pose->auc_20)},
                 {"failures", g.pose_failures},
                 {"undefined", g.pose_undefined}};
  }
  return j;
}

// A per_sample row of an evaluated sample.
nlohmann::json SampleRowJson(const SampleInference& s) {
  const FlowMetrics flow = s.flow.Result();
  nlohmann::json row = {{"key", s.key},
                        {"dataset", s.dataset},
                        {"task", s.task},
                        {"pixels", flow.count},
                        {"epe", NumberOrNull(flow.epe)},
                        {"fl_all", NumberOrNull(flow.fl_all)}};
  if (s.task == "stereo") {
    const DisparityMetrics d = s.disparity.Result();
    row["disparity_epe"] = NumberOrNull(d.epe);
    row["d1"] = NumberOrNull(d.d1);
  }
  if (s.has_geometry) {
    row["abs_rel"] = NumberOrNull(s.depth.Result().abs_rel);
    // null: undefined (no GT translation) or failed (+inf).
    row["pose_error_deg"] = NumberOrNull(s.pose_error_deg);
    row["pose_failed"] = std::isinf(s.pose_error_deg);
    row["pose_matches"] = s.pose_matches;
  }
  return row;
}

}  // namespace

nlohmann::json InferenceReport::ToJson() const {
  nlohmann::json groups_json = nlohmann::json::array();
  for (const GroupInference& g : groups) groups_json.push_back(GroupJson(g));
  nlohmann::json errors_json = nlohmann::json::array();
  nlohmann::json per_sample = nlohmann::json::array();
  for (const SampleInference& s : samples) {
    if (!s.error.empty()) {
      errors_json.push_back({{"key", s.key}, {"error", s.error}});
    } else {
      per_sample.push_back(SampleRowJson(s));
    }
  }
  nlohmann::json estimates_json = nlohmann::json::array();
  for (const char* task : {"flow", "stereo", "posed"})
    if (estimates.Estimates(task)) estimates_json.push_back(task);
  nlohmann::json not_applicable_json = nlohmann::json::array();
  for (const NotApplicableGroup& g : not_applicable) {
    not_applicable_json.push_back(
        {{"dataset", g.dataset}, {"task", g.task}, {"samples", g.samples}});
  }
  nlohmann::json j = {
      {"path", path.string()},
      {"matcher", matcher},
      {"model_sha256",
       model_sha256.empty() ? nlohmann::json() : nlohmann::json(model_sha256)},
      {"estimates", estimates_json},
      {"samples", samples.size()},
      {"evaluated", evaluated()},
      {"groups", groups_json},
      {"not_applicable", not_applicable_json},
      {"errors", errors_json},
      {"per_sample", per_sample},
      {"seconds", seconds},
  };
  if (predictions) j["predictions"] = predictions->ToJson();
  return j;
}

std::string InferenceReport::Text() const {
  std::ostringstream out;
  out << "matcher " << matcher;
  if (!model_sha256.empty()) out << " (model sha256 " << model_sha256 << ")";
  out << " on " << path.string() << ": " << CountOf(samples.size(), "sample");
  if (!not_applicable.empty())
    out << " (" << not_applicable_samples() << " more not applicable)";
  out << "; estimates " << estimates.ToString() << "\n";
  for (const GroupInference& g : groups) {
    out << g.dataset << " / " << (g.task.empty() ? "?" : g.task) << ": "
        << CountOf(g.samples, "sample");
    if (g.errors > 0) out << " (" << g.errors << " not evaluated)";
    out << ", density " << Number(g.density, "%.3f") << "\n";
    out << "  flow: EPE " << Number(g.flow.epe) << " px, Fl-all "
        << Percent(g.flow.fl_all) << ", 1px accuracy "
        << Percent(g.flow.accuracy_1px) << "\n";
    if (g.disparity) {
      out << "  disparity: EPE " << Number(g.disparity->epe) << " px, D1 "
          << Percent(g.disparity->d1) << ", bad-1 "
          << Percent(g.disparity->bad_1) << ", bad-2 "
          << Percent(g.disparity->bad_2) << ", bad-3 "
          << Percent(g.disparity->bad_3) << "\n";
    }
    if (g.depth) {
      out << "  depth (vs depth from the GT flow): AbsRel "
          << Number(g.depth->abs_rel) << ", SqRel " << Number(g.depth->sq_rel)
          << ", RMSE " << Number(g.depth->rmse) << ", RMSE log "
          << Number(g.depth->rmse_log);
      if (g.without_geometry > 0)
        out << " (" << g.without_geometry << " samples without K / T_10)";
      out << "\n";
    }
    if (g.pose) {
      out << "  pose: AUC@5 " << Percent(g.pose->auc_5) << ", AUC@10 "
          << Percent(g.pose->auc_10) << ", AUC@20 " << Percent(g.pose->auc_20)
          << " (" << g.pose->count << " pairs, " << g.pose_failures
          << " failed";
      if (g.pose_undefined > 0)
        out << ", " << g.pose_undefined << " without translation left out";
      out << ")\n";
    }
  }
  if (!not_applicable.empty()) {
    out << "not applicable (" << matcher << " estimates "
        << estimates.ToString() << " only; no metrics):\n";
    for (const NotApplicableGroup& g : not_applicable) {
      out << "  " << g.dataset << " / " << (g.task.empty() ? "?" : g.task)
          << ": " << g.samples << (g.samples == 1 ? " sample" : " samples")
          << "\n";
    }
  }
  const uint64_t n_errors = errors();
  if (n_errors > 0) {
    out << n_errors << " samples not evaluated:\n";
    uint64_t shown = 0;
    for (const SampleInference& s : samples) {
      if (s.error.empty()) continue;
      if (++shown > 10) {
        out << "  ...\n";
        break;
      }
      out << "  " << s.key << ": " << s.error << "\n";
    }
  }
  if (predictions) out << "predictions: " << predictions->BriefReport() << "\n";
  return out.str();
}

}  // namespace panconvert
