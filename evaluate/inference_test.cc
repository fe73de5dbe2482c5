#include "evaluate/inference.h"

#include "formats/image.h"
#include "formats/shard_reader.h"
#include "pipeline/sample_list_source.h"
#include "pipeline/shard_pipeline.h"
#include "readers/reader.h"
#include "synth/ray_caster.h"

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr int kWidth = 160;
constexpr int kHeight = 120;

PinholeCamera TestCamera() {
  PinholeCamera k;
  k.width = kWidth;
  k.height = kHeight;
  k.fx = 150.0;
  k.fy = 150.0;
  k.cx = 79.5;
  k.cy = 59.5;
  return k;
}

std::string ImageId(const cv::Mat& image0, const cv::Mat& image1) {
  const cv::Mat a = image0.isContinuous() ? image0 : image0.clone();
  const cv::Mat b = image1.isContinuous() ? image1 : image1.clone();
  return std::string(reinterpret_cast<const char*>(a.data),
                     a.total() * a.elemSize()) +
         std::string(reinterpret_cast<const char*>(b.data),
                     b.total() * b.elemSize());
}

// A "matcher" that knows the ground truth of the pairs it was given (both
// directions), plus an optional constant offset: the metrics must then be
// exactly 0 (offset 0) or the offset.
class GroundTruthMatcher : public Matcher {
 public:
  explicit GroundTruthMatcher(float offset_u = 0.0f) : offset_u_(offset_u) {}
  std::string_view Name() const override { return "gt"; }
  void Add(const cv::Mat& image0, const cv::Mat& image1, FlowField flow) {
    truth_[ImageId(image0, image1)] = std::move(flow);
  }
  FlowField Match(const cv::Mat& image0, const cv::Mat& image1) const override {
    const auto it = truth_.find(ImageId(image0, image1));
    if (it == truth_.end())
      throw std::invalid_argument("GroundTruthMatcher: unknown pair");
    FlowField field{it->second.flow.clone(), it->second.valid.clone()};
    if (offset_u_ != 0.0f) {
      field.flow.forEach<cv::Vec2f>([&](cv::Vec2f& f, const int* p) {
        if (field.valid.at<uint8_t>(p[0], p[1]) != 0) f[0] += offset_u_;
      });
    }
    return field;
  }

 private:
  float offset_u_;
  std::map<std::string, FlowField> truth_;
};

// Zero flow everywhere: the baseline a matcher must beat.
class ZeroMatcher : public Matcher {
 public:
  std::string_view Name() const override { return "zero"; }
  FlowField Match(const cv::Mat& image0, const cv::Mat&) const override {
    return FlowField{cv::Mat(image0.size(), CV_32FC2, cv::Scalar(0, 0)),
                     cv::Mat(image0.size(), CV_8UC1, cv::Scalar(255))};
  }
};

struct View {
  RayCastCamera camera;
  cv::Mat image;
  cv::Mat depth;
};

View RenderView(const Scene& scene, const Rigid3d& cam_from_world) {
  const RayCastCamera camera(TestCamera(), cam_from_world);
  RenderResult render = Render(scene, camera);
  return View{camera, render.image, render.depth};
}

FlowField GroundTruthFlow(const Scene& scene, const View& a, const View& b) {
  const CorrespondenceResult c = Correspondence(scene, a.camera, b.camera);
  return FlowField{c.MaskedFlow(), c.valid.clone()};
}

// The synthetic store: dataset "synth_posed" (two pairs, both directions,
// pinhole K and T_10), "synth_stereo" (a rectified pair, left and right
// reference) and "synth_flow" (one pair, task flow). Every GT flow is the
// ray-cast correspondence (exact), stored as float32.
struct SyntheticStore {
  std::vector<Sample> samples;
  GroundTruthMatcher exact;
  GroundTruthMatcher offset{0.5f};
  cv::Mat true_depth;  // planar depth of the first posed sample's img0
};

Sample MakeSample(const std::string& key,
                  const std::string& dataset,
                  const std::string& task,
                  const View& v0,
                  const View& v1,
                  const FlowField& flow,
                  const std::string& reverse_key) {
  Sample s;
  s.key = key;
  s.image0 = EncodePng(v0.image);
  s.image1 = EncodePng(v1.image);
  s.flow = flow;
  s.meta = {{"dataset", dataset},
            {"task", task},
            {"key", key},
            {"reverse_key", reverse_key},
            {"size0", {kWidth, kHeight}},
            {"size1", {kWidth, kHeight}},
            {"camera_model", "pinhole"},
            {"K0", CameraMatrixJson(150.0, 150.0, 79.5, 59.5)},
            {"K1", CameraMatrixJson(150.0, 150.0, 79.5, 59.5)}};
  if (task == "posed") {
    const Rigid3d cam1_from_cam0 =
        v1.camera.cam_from_world() * v0.camera.cam_from_world().Inverse();
    s.meta["T_10"] = PoseMatrixJson(cam1_from_cam0);
  }
  return s;
}

void AddPair(SyntheticStore* store,
             const Scene& scene,
             const std::string& dataset,
             const std::string& task,
             const std::string& key,
             const View& v0,
             const View& v1,
             const char* side0 = nullptr,
             const char* side1 = nullptr) {
  const FlowField forward = GroundTruthFlow(scene, v0, v1);
  const FlowField backward = GroundTruthFlow(scene, v1, v0);
  Sample s01 =
      MakeSample(key + "_fw", dataset, task, v0, v1, forward, key + "_bw");
  Sample s10 =
      MakeSample(key + "_bw", dataset, task, v1, v0, backward, key + "_fw");
  if (side0 != nullptr) s01.meta["reference"] = side0;
  if (side1 != nullptr) s10.meta["reference"] = side1;
  store->samples.push_back(std::move(s01));
  store->samples.push_back(std::move(s10));
  for (GroundTruthMatcher* m : {&store->exact, &store->offset}) {
    m->Add(v0.image, v1.image, forward);
    m->Add(v1.image, v0.image, backward);
  }
}

const SyntheticStore& Store() {
  static const SyntheticStore* store = [] {
    auto* s = new SyntheticStore;
    const Scene scene = MakeDemoScene();
    const Vector3d target(0.0, -0.5, 2.0);
    const View a = RenderView(scene, LookAt(Vector3d(0.0, -1.2, -2.0), target));
    const View b =
        RenderView(scene, LookAt(Vector3d(0.35, -1.05, -1.8), target));
    const View c =
        RenderView(scene, LookAt(Vector3d(-0.3, -1.3, -2.1), target));
    s->true_depth = a.depth.clone();
    AddPair(s, scene, "synth_posed", "posed", "synth_posed_ab", a, b);
    AddPair(s, scene, "synth_posed", "posed", "synth_posed_ac", a, c);
    // Rectified stereo: the right camera is 0.2 to the right of the left one.
    const Rigid3d left = LookAt(Vector3d(0.0, -1.0, -2.0), target);
    const Rigid3d right =
        Rigid3d{Matrix3d::Identity(), Vector3d(-0.2, 0.0, 0.0)} * left;
    const View l = RenderView(scene, left);
    const View r = RenderView(scene, right);
    AddPair(s,
            scene,
            "synth_stereo",
            "stereo",
            "synth_stereo_lr",
            l,
            r,
            "left",
            "right");
    const View d =
        RenderView(scene, LookAt(Vector3d(0.2, -1.1, -1.85), target));
    AddPair(s, scene, "synth_flow", "flow", "synth_flow_bd", b, d);
    return s;
  }();
  return *store;
}

fs::path WriteStore(const std::string& name, std::vector<Sample> samples) {
  const fs::path dir = fs::path(::testing::TempDir()) / ("inference_" + name);
  fs::remove_all(dir);
  WriteSampleShards(std::move(samples), dir, 3);
  return dir;
}

const GroupInference& Group(const InferenceReport& report,
                            const std::string& dataset) {
  for (const GroupInference& g : report.groups)
    if (g.dataset == dataset) return g;
  throw std::runtime_error("no group " + dataset);
}

TEST(Inference, GroundTruthMatcherGivesExactMetrics) {
  const SyntheticStore& store = Store();
  const fs::path dir = WriteStore("exact", store.samples);
  InferenceOptions options;
  options.threads = 2;
  const InferenceReport report = EvaluateShards(dir, store.exact, options);
  EXPECT_EQ(report.errors(), 0u) << report.Text();
  ASSERT_EQ(report.groups.size(), 3u);

  const GroupInference& posed = Group(report, "synth_posed");
  EXPECT_EQ(posed.samples, 4u);
  EXPECT_GT(posed.flow.count, 4 * 10000);
  EXPECT_EQ(posed.density, 1.0);
  EXPECT_EQ(posed.flow.epe, 0.0);
  ASSERT_TRUE(posed.depth.has_value());
  EXPECT_GT(posed.depth->count, 4 * 5000);
  EXPECT_LT(posed.depth->abs_rel, 1e-4);
  std::cout << "GT matcher: AbsRel " << posed.depth->abs_rel << ", AUC@5 "
            << posed.pose->auc_5 << "; depth from the stored GT flow vs the "
            << "rendered depth: see below\n";
  ASSERT_TRUE(posed.pose.has_value());
  EXPECT_EQ(posed.pose->count, 4);
  EXPECT_EQ(posed.pose_failures, 0u);
  EXPECT_GT(posed.pose->auc_5, 0.999);
  EXPECT_FALSE(posed.disparity.has_value());

  const GroupInference& stereo = Group(report, "synth_stereo");
  ASSERT_TRUE(stereo.disparity.has_value());
  EXPECT_GT(stereo.disparity->count, 2 * 10000);
  EXPECT_EQ(stereo.disparity->epe, 0.0);
  EXPECT_EQ(stereo.disparity->d1, 0.0);
  EXPECT_EQ(stereo.disparity->bad_1, 0.0);
  EXPECT_FALSE(stereo.depth.has_value());

  const GroupInference& flow = Group(report, "synth_flow");
  EXPECT_EQ(flow.flow.epe, 0.0);
  EXPECT_EQ(flow.flow.fl_all, 0.0);
  EXPECT_EQ(flow.flow.accuracy_1px, 1.0);

  // The depth the metrics compare against (triangulated from the stored GT
  // flow) is the rendered depth.
  const Sample first = ShardDataset(dir).GetSample("synth_posed_ab_fw");
  const FlowToDepthResult gt_depth =
      FlowPoseToDepth(first.flow.flow,
                      first.flow.valid,
                      *CameraFromSampleMeta(first.meta, 0),
                      *CameraFromSampleMeta(first.meta, 1),
                      *PoseFromSampleMeta(first.meta));
  const DepthMetrics check =
      EvaluateDepth(gt_depth.depth, store.true_depth, gt_depth.valid);
  EXPECT_GT(check.count, 5000);
  EXPECT_LT(check.abs_rel, 1e-4);
  std::cout << "triangulated GT depth vs rendered: AbsRel " << check.abs_rel
            << " over " << check.count << " pixels\n";

  const nlohmann::json json = report.ToJson();
  EXPECT_EQ(json["matcher"], "gt");
  EXPECT_EQ(json["groups"].size(), 3u);
  ASSERT_EQ(json["per_sample"].size(), store.samples.size());
  for (const nlohmann::json& row : json["per_sample"]) {
    EXPECT_EQ(row["epe"], 0.0) << row.dump();
    if (row["task"] == "posed") {
      std::cout << row.dump() << "\n";
      EXPECT_LT(row["pose_error_deg"].get<double>(), 0.1) << row.dump();
      EXPECT_GT(row["pose_matches"].get<int>(), 50) << row.dump();
    }
  }
}

TEST(Inference, OffsetPredictionGivesItsError) {
  const SyntheticStore& store = Store();
  const fs::path dir = WriteStore("offset", store.samples);
  const InferenceReport report = EvaluateShards(dir, store.offset);
  EXPECT_EQ(report.errors(), 0u) << report.Text();
  const GroupInference& flow = Group(report, "synth_flow");
  EXPECT_NEAR(flow.flow.epe, 0.5, 1e-6);
  EXPECT_EQ(flow.flow.accuracy_1px, 1.0);
  EXPECT_EQ(flow.flow.outlier_1px, 0.0);
  // u + 0.5 is d - 0.5 for the left reference, d + 0.5 for the right one.
  const GroupInference& stereo = Group(report, "synth_stereo");
  EXPECT_NEAR(stereo.disparity->epe, 0.5, 1e-6);
  EXPECT_EQ(stereo.disparity->bad_1, 0.0);
  // A biased flow moves the triangulated depth and the pose.
  const GroupInference& posed = Group(report, "synth_posed");
  EXPECT_GT(posed.depth->abs_rel, 1e-3);
  EXPECT_GT(posed.depth->count, 0);
}

TEST(Inference, DisOnTexturedPairsIsPlausible) {
  const SyntheticStore& store = Store();
  const fs::path dir = WriteStore("dis", store.samples);
  const std::unique_ptr<Matcher> dis = MakeDisMatcher();
  InferenceOptions options;
  options.threads = 2;
  const InferenceReport report = EvaluateShards(dir, *dis, options);
  const InferenceReport zero = EvaluateShards(dir, ZeroMatcher(), options);
  std::cout << report.Text() << zero.Text();
  EXPECT_EQ(report.errors(), 0u);
  for (const GroupInference& g : report.groups) {
    const GroupInference& z = Group(zero, g.dataset);
    EXPECT_EQ(g.density, 1.0) << g.dataset;
    EXPECT_GT(g.flow.epe, 0.0) << g.dataset;
    EXPECT_LT(g.flow.epe, 1.0) << g.dataset;
    EXPECT_LT(g.flow.epe, 0.2 * z.flow.epe) << g.dataset;
    EXPECT_LT(g.flow.fl_all, 0.5 * z.flow.fl_all) << g.dataset;
  }
  const GroupInference& stereo = Group(report, "synth_stereo");
  EXPECT_LT(stereo.disparity->epe, 1.0);
  EXPECT_LT(stereo.disparity->epe,
            0.2 * Group(zero, "synth_stereo").disparity->epe);
  const GroupInference& posed = Group(report, "synth_posed");
  EXPECT_LT(posed.depth->abs_rel, 0.1);
  EXPECT_EQ(posed.pose->count, 4);
  EXPECT_EQ(posed.pose_failures, 0u);
  EXPECT_GT(posed.pose->auc_20, 0.5);
  // Zero flow triangulates to depths far from the truth.
  EXPECT_GT(Group(zero, "synth_posed").depth->abs_rel,
            5 * posed.depth->abs_rel);
  EXPECT_EQ(Group(zero, "synth_posed").pose_failures, 4u);
}

TEST(Inference, SgbmUsesTheReferenceSideOfEachStereoSample) {
  const SyntheticStore& store = Store();
  std::vector<Sample> stereo;
  for (const Sample& s : store.samples)
    if (s.meta.at("task") == "stereo") stereo.push_back(s);
  ASSERT_EQ(stereo.size(), 2u);
  const fs::path dir = WriteStore("sgbm", stereo);
  SgbmMatcherOptions left;
  left.num_disparities = 32;
  SgbmMatcherOptions right = left;
  right.reference = StereoSide::kRightReference;
  const std::unique_ptr<Matcher> sgbm_left = MakeSgbmMatcher(left);
  const std::unique_ptr<Matcher> sgbm_right = MakeSgbmMatcher(right);
  InferenceOptions options;
  options.right_reference_matcher = sgbm_right.get();
  const InferenceReport report = EvaluateShards(dir, *sgbm_left, options);
  // Without the right-side matcher, the right-reference sample is matched
  // the wrong way round.
  const InferenceReport one_side = EvaluateShards(dir, *sgbm_left);
  std::cout << report.Text() << one_side.Text();
  ASSERT_EQ(report.groups.size(), 1u);
  const GroupInference& g = report.groups[0];
  EXPECT_GT(g.density, 0.5);
  EXPECT_LT(g.disparity->epe, 1.0);
  EXPECT_LT(g.disparity->bad_3, 0.05);
  EXPECT_GT(one_side.groups[0].disparity->bad_3, 0.2);
}

TEST(Inference, PredictionsAreShardsThatVerify) {
  const SyntheticStore& store = Store();
  std::vector<Sample> samples = store.samples;
  // A sample that cannot be decoded: img1 is a truncated PNG.
  Sample odd = samples.front();
  odd.key = "synth_flow_odd";
  odd.meta["key"] = odd.key;
  odd.meta["dataset"] = "synth_flow";
  odd.meta["task"] = "flow";
  odd.meta.erase("reverse_key");
  odd.image1.resize(64);
  samples.push_back(odd);
  const fs::path dir = WriteStore("pred_in", samples);
  const fs::path out = fs::path(::testing::TempDir()) / "inference_pred_out";
  fs::remove_all(out);
  InferenceOptions options;
  options.out_dir = out;
  options.threads = 2;
  options.model_sha256 = "00ff";
  const InferenceReport report = EvaluateShards(dir, store.exact, options);
  ASSERT_EQ(report.errors(), 1u);
  const std::string error =
      report.ToJson()["errors"][0]["error"].get<std::string>();
  EXPECT_NE(error.find("synth_flow_odd.img1.png"), std::string::npos) << error;
  ASSERT_TRUE(report.predictions.has_value());
  EXPECT_EQ(report.predictions->written_samples, store.samples.size());
  EXPECT_EQ(report.predictions->rejected_samples, 1u);
  // Evaluation with --out gives the same metrics as without.
  const InferenceReport plain = EvaluateShards(dir, store.exact);
  EXPECT_EQ(plain.ToJson()["groups"], report.ToJson()["groups"]);

  const VerifyReport verify = VerifyShards(out);
  EXPECT_TRUE(verify.ok()) << verify.ToJson().dump();
  const ShardDataset predicted(out);
  const ShardDataset original(dir);
  ASSERT_EQ(predicted.size(), store.samples.size());
  for (const std::string& key : predicted.keys()) {
    const Sample p = predicted.GetSample(key);
    const Sample o = original.GetSample(key);
    EXPECT_EQ(p.image0, o.image0) << key;
    EXPECT_EQ(p.image1, o.image1) << key;
    EXPECT_EQ(cv::norm(p.flow.flow, o.flow.flow, cv::NORM_INF), 0.0) << key;
    EXPECT_EQ(cv::norm(p.flow.valid, o.flow.valid, cv::NORM_INF), 0.0) << key;
    EXPECT_EQ(p.meta["prediction"]["matcher"], "gt");
    EXPECT_EQ(p.meta["prediction"]["model_sha256"], "00ff");
    EXPECT_EQ(p.meta["dataset"], o.meta["dataset"]);
    EXPECT_EQ(p.meta.contains("T_10"), o.meta.contains("T_10"));
    if (o.meta.contains("T_10")) {
      EXPECT_EQ(p.meta.at("T_10"), o.meta.at("T_10"));
    }
  }
  // The predictions can be evaluated again (as a matcher would see them).
  const InferenceReport again = EvaluateShards(out, store.exact);
  EXPECT_EQ(again.errors(), 0u);
  EXPECT_EQ(Group(again, "synth_posed").flow.epe, 0.0);
}

TEST(Inference, StereoWithoutReferenceAndLimit) {
  const SyntheticStore& store = Store();
  std::vector<Sample> samples = store.samples;
  for (Sample& s : samples)
    if (s.meta["task"] == "stereo") s.meta.erase("reference");
  const fs::path dir = WriteStore("noref", samples);
  InferenceOptions options;
  options.limit = 1;
  const InferenceReport report = EvaluateShards(dir, store.exact, options);
  // One sample per dataset.
  EXPECT_EQ(report.samples.size(), 3u);
  const GroupInference& stereo = Group(report, "synth_stereo");
  EXPECT_EQ(stereo.errors, 1u);
  EXPECT_NE(report.Text().find("reference"), std::string::npos);
}

// Another matcher with the tasks of a row of the table, e.g. SGBM's.
class TaskRestrictedMatcher : public Matcher {
 public:
  TaskRestrictedMatcher(const Matcher& inner, MatcherTasks tasks)
      : inner_(inner), tasks_(tasks) {}
  std::string_view Name() const override { return "restricted"; }
  MatcherTasks Tasks() const override { return tasks_; }
  FlowField Match(const cv::Mat& image0, const cv::Mat& image1) const override {
    ++calls_;
    return inner_.Match(image0, image1);
  }
  int calls() const { return calls_; }

 private:
  const Matcher& inner_;
  MatcherTasks tasks_;
  mutable std::atomic<int> calls_{0};
};

// Every sample in one dataset "mixed": 2 flow, 2 stereo, 4 posed.
std::vector<Sample> MixedSamples() {
  std::vector<Sample> samples = Store().samples;
  for (Sample& s : samples) s.meta["dataset"] = "mixed";
  return samples;
}

TEST(Inference, OnlyTheEstimatedTasksAreEvaluated) {
  const SyntheticStore& store = Store();
  const fs::path dir = WriteStore("mixed", MixedSamples());
  const TaskRestrictedMatcher stereo_only(store.exact,
                                          MatcherTasks{false, true, false});
  const fs::path out = fs::path(::testing::TempDir()) / "inference_mixed_out";
  fs::remove_all(out);
  InferenceOptions options;
  options.out_dir = out;
  const InferenceReport report = EvaluateShards(dir, stereo_only, options);
  // Only the stereo pair was matched (both directions), nothing else.
  EXPECT_EQ(stereo_only.calls(), 2);
  ASSERT_EQ(report.groups.size(), 1u);
  EXPECT_EQ(report.groups[0].task, "stereo");
  EXPECT_EQ(report.groups[0].samples, 2u);
  ASSERT_EQ(report.not_applicable.size(), 2u);
  EXPECT_EQ(report.not_applicable[0].task, "flow");
  EXPECT_EQ(report.not_applicable[0].samples, 2u);
  EXPECT_EQ(report.not_applicable[1].task, "posed");
  EXPECT_EQ(report.not_applicable[1].samples, 4u);
  EXPECT_EQ(report.NothingEvaluatedReason(), "");
  const nlohmann::json json = report.ToJson();
  EXPECT_EQ(json["estimates"], nlohmann::json::array({"stereo"}));
  EXPECT_EQ(json["not_applicable"][1]["samples"], 4);
  EXPECT_EQ(json["per_sample"].size(), 2u);
  EXPECT_NE(report.Text().find("not applicable"), std::string::npos);
  // The predictions hold the evaluated samples only.
  ASSERT_TRUE(report.predictions.has_value());
  EXPECT_EQ(ShardDataset(out).size(), 2u);
}

TEST(Inference, LimitIsPerDatasetAndTask) {
  const SyntheticStore& store = Store();
  const fs::path dir = WriteStore("mixed_limit", MixedSamples());
  InferenceOptions options;
  options.limit = 1;
  const InferenceReport all_tasks = EvaluateShards(dir, store.exact, options);
  ASSERT_EQ(all_tasks.groups.size(), 3u);
  for (const GroupInference& g : all_tasks.groups)
    EXPECT_EQ(g.samples, 1u) << g.task;
  const TaskRestrictedMatcher flow_only(store.exact,
                                        MatcherTasks{true, false, false});
  const InferenceReport flow = EvaluateShards(dir, flow_only, options);
  ASSERT_EQ(flow.groups.size(), 1u);
  EXPECT_EQ(flow.groups[0].samples, 1u);
  ASSERT_EQ(flow.not_applicable.size(), 2u);
  EXPECT_EQ(flow.not_applicable[0].samples, 1u);
  EXPECT_EQ(flow.not_applicable[1].samples, 1u);
}

TEST(Inference, NothingEvaluatedSaysWhy) {
  const SyntheticStore& store = Store();
  std::vector<Sample> flow_samples;
  for (const Sample& s : store.samples)
    if (s.meta.at("task") == "flow") flow_samples.push_back(s);
  const fs::path dir = WriteStore("flow_only", flow_samples);
  const TaskRestrictedMatcher stereo_only(store.exact,
                                          MatcherTasks{false, true, false});
  const fs::path out = fs::path(::testing::TempDir()) / "inference_none_out";
  fs::remove_all(out);
  InferenceOptions options;
  options.out_dir = out;
  const InferenceReport none = EvaluateShards(dir, stereo_only, options);
  EXPECT_EQ(stereo_only.calls(), 0);
  EXPECT_EQ(none.evaluated(), 0u);
  const std::string reason = none.NothingEvaluatedReason();
  EXPECT_NE(reason.find("not applicable"), std::string::npos) << reason;
  EXPECT_NE(reason.find("synth_flow / flow 2"), std::string::npos) << reason;
  EXPECT_FALSE(fs::exists(out));  // no prediction folder started

  // Every sample unreadable: img1 truncated.
  for (Sample& s : flow_samples) s.image1.resize(64);
  const fs::path broken = WriteStore("flow_broken", flow_samples);
  const InferenceReport unreadable = EvaluateShards(broken, store.exact);
  EXPECT_EQ(unreadable.errors(), 2u);
  const std::string why = unreadable.NothingEvaluatedReason();
  EXPECT_NE(why.find("could be read or matched"), std::string::npos) << why;
  EXPECT_NE(why.find("img1.png"), std::string::npos) << why;

  const fs::path empty = WriteStore("empty", {});
  const InferenceReport nothing = EvaluateShards(empty, store.exact);
  EXPECT_NE(nothing.NothingEvaluatedReason().find("holds no sample"),
            std::string::npos)
      << nothing.NothingEvaluatedReason();
}

// Matches only images of one size, as the real matchers, and returns the
// constant flow (0.25, 0).
class SameSizeMatcher : public Matcher {
 public:
  std::string_view Name() const override { return "same_size"; }
  FlowField Match(const cv::Mat& image0, const cv::Mat& image1) const override {
    if (image0.size() != image1.size())
      throw std::invalid_argument("SameSizeMatcher: two sizes");
    return FlowField{cv::Mat(image0.size(), CV_32FC2, cv::Scalar(0.25, 0)),
                     cv::Mat(image0.size(), CV_8UC1, cv::Scalar(255))};
  }
};

TEST(Inference, ImagesOfTwoSizesAreMatchedOnACommonCanvas) {
  const SyntheticStore& store = Store();
  // The first posed pair with img1 cropped on the right and bottom (its
  // pixels keep their coordinates, so the GT flow stays right where it lands
  // inside the crop).
  Sample sample = store.samples.front();
  const cv::Mat image1 = DecodeImage(sample.image1, "img1", cv::IMREAD_COLOR);
  sample.image1 = EncodePng(image1(cv::Rect(0, 0, kWidth - 30, kHeight - 20)));
  sample.meta["size1"] = {kWidth - 30, kHeight - 20};
  sample.meta.erase("reverse_key");
  const fs::path dir = WriteStore("sizes", {sample});
  const fs::path out = fs::path(::testing::TempDir()) / "inference_sizes_out";
  fs::remove_all(out);
  InferenceOptions options;
  options.out_dir = out;
  const InferenceReport report =
      EvaluateShards(dir, SameSizeMatcher(), options);
  ASSERT_EQ(report.errors(), 0u) << report.Text();
  const GroupInference& g = report.groups.at(0);
  EXPECT_EQ(g.flow.count, cv::countNonZero(sample.flow.valid));
  const Sample p = ShardDataset(out).GetSample(sample.key);
  EXPECT_EQ(p.flow.flow.size(), cv::Size(kWidth, kHeight));
  EXPECT_EQ(p.flow.flow.at<cv::Vec2f>(5, 7), cv::Vec2f(0.25f, 0.0f));
}

// A quarter-turned stereo sample (augmentation.k = 1) carries its disparity
// in v: an error of the prediction in u (across the baseline after the turn)
// is then no disparity error.
TEST(Inference, QuarterTurnedStereoTakesTheDisparityFromV) {
  const SyntheticStore& store = Store();
  Sample turned;
  for (const Sample& s : store.samples)
    if (s.key == "synth_stereo_lr_fw") turned = s;
  ASSERT_FALSE(turned.key.empty());
  const cv::Mat image0 = DecodeImage(turned.image0, "img0", cv::IMREAD_COLOR);
  const cv::Mat image1 = DecodeImage(turned.image1, "img1", cv::IMREAD_COLOR);
  cv::Mat rotated0, rotated1, flow, valid;
  cv::rotate(image0, rotated0, cv::ROTATE_90_COUNTERCLOCKWISE);
  cv::rotate(image1, rotated1, cv::ROTATE_90_COUNTERCLOCKWISE);
  cv::rotate(turned.flow.flow, flow, cv::ROTATE_90_COUNTERCLOCKWISE);
  cv::rotate(turned.flow.valid, valid, cv::ROTATE_90_COUNTERCLOCKWISE);
  // Counter-clockwise: (x, y) -> (y, W - 1 - x), so (u, v) -> (v, -u).
  flow.forEach<cv::Vec2f>([](cv::Vec2f& f, const int*) {
    f = cv::Vec2f(f[1], f[0] == 0.0f ? 0.0f : -f[0]);
  });
  turned.image0 = EncodePng(rotated0);
  turned.image1 = EncodePng(rotated1);
  turned.flow = FlowField{flow, valid};
  turned.meta["size0"] = {kHeight, kWidth};
  turned.meta["size1"] = {kHeight, kWidth};
  turned.meta["augmentation"] = {{"k", 1}, {"dy", 0}};
  turned.meta.erase("reverse_key");
  turned.meta.erase("K0");
  turned.meta.erase("K1");
  const fs::path dir = WriteStore("turned", {turned});
  GroundTruthMatcher offset(0.5f);
  offset.Add(rotated0, rotated1, turned.flow);
  const InferenceReport report = EvaluateShards(dir, offset);
  ASSERT_EQ(report.errors(), 0u) << report.Text();
  const GroupInference& g = report.groups.at(0);
  EXPECT_NEAR(g.flow.epe, 0.5, 1e-6);
  ASSERT_TRUE(g.disparity.has_value());
  EXPECT_GT(g.disparity->count, 10000);
  EXPECT_EQ(g.disparity->epe, 0.0);
  // The GT disparity really is in v: u is the unturned v (0 up to rounding).
  cv::Mat u, v;
  cv::extractChannel(flow, u, 0);
  cv::extractChannel(flow, v, 1);
  EXPECT_LT(cv::norm(u, cv::NORM_INF), 1e-9);
  EXPECT_GT(cv::norm(v, cv::NORM_INF), 1.0);
}

TEST(Inference, CameraAndPoseFromMeta) {
  nlohmann::json meta = {{"size0", {64, 48}},
                         {"size1", {64, 48}},
                         {"K0", CameraMatrixJson(50, 51, 31.5, 23.5)}};
  const std::optional<Camera> camera = CameraFromSampleMeta(meta, 0);
  ASSERT_TRUE(camera.has_value());
  const auto& pinhole = std::get<PinholeCamera>(*camera);
  EXPECT_EQ(pinhole.fy, 51.0);
  EXPECT_EQ(pinhole.width, 64);
  EXPECT_FALSE(CameraFromSampleMeta(meta, 1).has_value());  // no K1
  EXPECT_FALSE(PoseFromSampleMeta(meta).has_value());
  meta["K1"] = {{50, 0, 31.5}, {0, 51}, {0, 0, 1}};
  EXPECT_THROW(CameraFromSampleMeta(meta, 1), std::invalid_argument);
  meta["T_10"] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 2, 0}, {0, 0, 0, 1}};
  EXPECT_THROW(PoseFromSampleMeta(meta), std::invalid_argument);
  meta["camera_model"] = "fisheye";
  EXPECT_THROW(CameraFromSampleMeta(meta, 0), std::invalid_argument);
}

}  // namespace
}  // namespace panconvert
