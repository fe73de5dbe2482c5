#pragma once

// Test helpers of the reader tests: synthetic trees shared by the tests of
// one binary, and files read while planning that become planned rejects
// (dataset_reader.h, PlanningReject) instead of errors of open().

#include "core/depth_flow.h"
#include "core/types.h"
#include "formats/file_error.h"
#include "formats/test_util.h"
#include "pipeline/shard_pipeline.h"
#include "readers/reader.h"
#include "synth/ray_caster.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <system_error>
#include <unistd.h>
#include <vector>

namespace panconvert::testing {

// The synthetic tree called `name`, written by `synth(dir)` on first use and
// shared by every later test of the binary (rendering is the cost; tests
// that damage it work on a copy). The trees are removed when the binary
// ends.
inline const std::filesystem::path& CachedSynthTree(
    const std::string& name,
    const std::function<void(const std::filesystem::path& dir)>& synth) {
  struct Trees {
    std::map<std::string, std::filesystem::path> dirs;
    ~Trees() {
      for (const auto& [tree, dir] : dirs) std::filesystem::remove_all(dir);
    }
  };
  static Trees trees;
  auto it = trees.dirs.find(name);
  if (it != trees.dirs.end()) return it->second;
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("panconvert_synth_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  synth(dir);
  return trees.dirs.emplace(name, dir).first->second;
}

// Expects `open()` to succeed and to give a planned reject whose conversion
// throws a FileError whose message holds `name` and `reason`.
inline void ExpectPlanningReject(
    const std::function<std::unique_ptr<SampleSource>()>& open,
    const std::string& name,
    const std::string& reason) {
  std::unique_ptr<SampleSource> source;
  try {
    source = open();
  } catch (const FileError& e) {
    ADD_FAILURE() << "open() threw instead of planning a reject: " << e.what();
    return;
  }
  std::string seen;
  for (size_t i = 0; i < source->NumSamples(); ++i) {
    if (!source->Describe(i).planning_error) continue;
    try {
      source->Convert(i);
      ADD_FAILURE() << "planned reject " << i << " converted";
    } catch (const FileError& e) {
      const std::string what = e.what();
      if (what.find(name) != std::string::npos &&
          what.find(reason) != std::string::npos) {
        return;
      }
      seen += "\n  " + what;
    }
  }
  ADD_FAILURE() << "no planned reject naming '" << name << "' with '" << reason
                << "'; planned rejects:" << seen;
}

// ---------------------------------------------------------------------------
// The posed readers' tests (Dynamic Replica, Hypersim, TartanAir, Virtual
// KITTI 2): each renders one synthetic tree per binary, hands every test a
// copy of it to change, and removes the test's folder afterwards (the copies
// are tens of MB).

// A copy, at TestDir() / reader.name(), of `reader`'s synthetic tree of
// `sequences` x `frames` from `seed`, which CachedSynthTree renders once per
// binary.
inline std::filesystem::path CopyOfSharedSynthTree(const Reader& reader,
                                                   uint64_t seed,
                                                   int sequences,
                                                   int frames) {
  const std::string name(reader.name());
  const std::filesystem::path& tree =
      CachedSynthTree(name, [&](const std::filesystem::path& dir) {
        SynthOptions synth;
        synth.out = dir;
        synth.seed = seed;
        synth.sequences = sequences;
        synth.frames = frames;
        reader.Synth(synth);
      });
  const std::filesystem::path copy = TestDir() / name;
  std::filesystem::copy(tree, copy, std::filesystem::copy_options::recursive);
  return copy;
}

// `reader` opened on `root` with these choices ("", empty, 0: the
// reader's default).
inline std::unique_ptr<SampleSource> OpenWithChoices(
    const Reader& reader,
    const std::filesystem::path& root,
    std::set<TaskKind> tasks,
    const std::string& split,
    const std::string& pass,
    const std::string& camera,
    uint64_t limit) {
  ReaderOptions options;
  options.root = root;
  options.tasks = std::move(tasks);
  options.split = split;
  options.pass = pass;
  options.camera = camera;
  options.limit = limit;
  return reader.Open(options);
}

// Opening an empty folder with `reader` is a FileError naming the folder
// and saying, in `reason`, what of the reader's layout it lacks (the
// conformance suite checks the naming for every reader; the reason is the
// reader's own).
inline void ExpectEmptyRootFileError(const Reader& reader,
                                     const std::string& reason) {
  const std::filesystem::path empty = TestDir() / "empty_root";
  std::filesystem::create_directories(empty);
  ReaderOptions options;
  options.root = empty;
  ExpectFileError([&] { reader.Open(options); }, empty.string(), reason);
  std::filesystem::remove_all(empty);
}

// A test fixture that removes the test's folder (TestDir()) after each test.
class TestRemovingItsDir : public ::testing::Test {
 protected:
  void TearDown() override {
    std::error_code error;
    std::filesystem::remove_all(TestDir(), error);
  }
};

// The keys of `source`'s samples in enumeration order.
inline std::vector<std::string> SampleKeysOf(const SampleSource& source) {
  std::vector<std::string> keys;
  for (size_t i = 0; i < source.NumSamples(); ++i) {
    keys.push_back(source.Describe(i).key);
  }
  return keys;
}

// The index of the sample called `key`; a test failure (and 0) when there is
// none.
inline size_t SampleIndexOf(const SampleSource& source,
                            const std::string& key) {
  for (size_t i = 0; i < source.NumSamples(); ++i) {
    if (source.Describe(i).key == key) return i;
  }
  ADD_FAILURE() << "no sample " << key;
  return 0;
}

// A posed sample's flow checked against the ray caster's projection of the
// stored planar depth `depth0` from `camera0` into `camera1`: valid only
// where that projection is in view and in front, and equal to it within
// 1e-4 px. Returns how far its validity agrees with the exact visibility of
// `scene` on the pixels that see geometry: the check of the readers whose
// posed flow is that projection (Dynamic Replica, TartanAir).
struct PosedFlowAgreement {
  int64_t compared = 0;  // valid pixels
  int64_t geometry = 0;  // pixels that see geometry
  int64_t agree = 0;     // of those, valid exactly where the scene's is

  PosedFlowAgreement& operator+=(const PosedFlowAgreement& other) {
    compared += other.compared;
    geometry += other.geometry;
    agree += other.agree;
    return *this;
  }
};

inline PosedFlowAgreement ExpectPosedFlowIsTheStoredDepthProjection(
    const FlowField& flow,
    const std::string& key,
    const Scene& scene,
    const cv::Mat& depth0,
    const RayCastCamera& camera0,
    const RayCastCamera& camera1) {
  const DepthProjectionResult stored =
      ProjectDepthMap(camera0, depth0, DepthKind::kPlanarZ, camera1);
  const CorrespondenceResult truth = Correspondence(scene, camera0, camera1);
  PosedFlowAgreement result;
  double max_error = 0.0;
  int64_t valid_not_in_view = 0;
  for (int y = 0; y < flow.flow.rows; ++y) {
    for (int x = 0; x < flow.flow.cols; ++x) {
      const bool valid = flow.valid.at<uint8_t>(y, x) == kValid;
      if (valid) {
        const auto status =
            static_cast<CorrespondenceStatus>(stored.status.at<uint8_t>(y, x));
        valid_not_in_view += status != CorrespondenceStatus::kValid;
        const cv::Vec2f f = flow.flow.at<cv::Vec2f>(y, x);
        const cv::Vec2d g = stored.flow.at<cv::Vec2d>(y, x);
        max_error =
            std::max({max_error, std::abs(f[0] - g[0]), std::abs(f[1] - g[1])});
        ++result.compared;
      }
      const auto true_status =
          static_cast<CorrespondenceStatus>(truth.status.at<uint8_t>(y, x));
      if (true_status == CorrespondenceStatus::kNoDepth) continue;
      ++result.geometry;
      result.agree += valid == (true_status == CorrespondenceStatus::kValid);
    }
  }
  EXPECT_EQ(valid_not_in_view, 0) << key;
  EXPECT_LE(max_error, 1e-4) << key;
  return result;
}

// A stereo sample made from stored depth (TartanAir, Virtual KITTI 2)
// checked against the ray caster's projection of that
// depth `depth` from `reference_camera` into `other_camera`: valid exactly
// where the projection lies in front (in view or not: stereo validity is
// "disparity defined") and equal to it within 1e-4 px on more than half the
// pixels; and against the exact disparity of `rig` in `scene` within
// `bound(d)` px of the dataset's depth storage.
inline void ExpectStereoIsTheStoredDepthProjection(
    const FlowField& flow,
    const std::string& key,
    const cv::Mat& depth,
    const RayCastCamera& reference_camera,
    const RayCastCamera& other_camera,
    const Scene& scene,
    const StereoRig& rig,
    StereoReference reference,
    const std::function<double(double disparity)>& bound) {
  const DepthProjectionResult projected = ProjectDepthMap(
      reference_camera, depth, DepthKind::kPlanarZ, other_camera);
  const StereoResult truth = StereoDisparity(scene, rig, reference);
  const bool left = reference == StereoReference::kLeft;
  double max_stored = 0.0, max_exact_excess = 0.0, max_exact = 0.0;
  int disagree = 0, compared_exact = 0;
  for (int y = 0; y < flow.flow.rows; ++y) {
    for (int x = 0; x < flow.flow.cols; ++x) {
      const auto status =
          static_cast<CorrespondenceStatus>(projected.status.at<uint8_t>(y, x));
      const bool defined = status == CorrespondenceStatus::kValid ||
                           status == CorrespondenceStatus::kOutOfView;
      const bool ours = flow.valid.at<uint8_t>(y, x) == kValid;
      if (ours != defined) ++disagree;
      if (!ours || !defined) continue;
      const cv::Vec2f got = flow.flow.at<cv::Vec2f>(y, x);
      const cv::Vec2d want = projected.flow.at<cv::Vec2d>(y, x);
      max_stored = std::max(
          {max_stored, std::abs(got[0] - want[0]), std::abs(got[1] - want[1])});
      if (truth.valid.at<uint8_t>(y, x) != kValid) continue;
      ++compared_exact;
      const double d = truth.disparity.at<double>(y, x);
      const double d_ours = left ? -got[0] : got[0];
      max_exact = std::max(max_exact, std::abs(d_ours - d));
      max_exact_excess =
          std::max(max_exact_excess, std::abs(d_ours - d) - bound(d));
    }
  }
  EXPECT_EQ(disagree, 0) << key;
  EXPECT_LE(max_stored, 1e-4) << key;
  EXPECT_GT(compared_exact, flow.flow.rows * flow.flow.cols / 2) << key;
  EXPECT_LE(max_exact_excess, 0.0) << key;
  std::printf("%s: max |error| %.3g px vs stored, %.3g px vs exact\n",
              key.c_str(),
              max_stored,
              max_exact);
}

// A posed sample's flow against the projection of its stored depth
// (`stored`), of that depth moved by its quantisation step nearer and
// farther (`nearer`, `farther`) and against the exact correspondence: where
// both are valid, the error against `exact` lies within the larger distance
// of the shifted projections from `stored` + 1e-4 px (the projection is
// monotonic in depth along the epipolar line). Virtual KITTI 2's centimetre
// depth; SceneFlow's float32 disparity is the same check.
struct QuantisedDepthFlowErrors {
  int64_t valid = 0;             // valid pixels
  int64_t valid_off_stored = 0;  // of those, not kValid in `stored`
  int64_t compared = 0;          // of those, kValid in `exact`
  double max_stored = 0.0;       // px, against `stored`
  double max_exact = 0.0;        // px, against `exact`
  double max_excess = -1.0;      // px beyond the bound
};

inline QuantisedDepthFlowErrors CompareWithQuantisedDepthProjection(
    const FlowField& flow,
    const DepthProjectionResult& stored,
    const DepthProjectionResult& nearer,
    const DepthProjectionResult& farther,
    const CorrespondenceResult& exact) {
  QuantisedDepthFlowErrors errors;
  for (int y = 0; y < flow.flow.rows; ++y) {
    for (int x = 0; x < flow.flow.cols; ++x) {
      if (flow.valid.at<uint8_t>(y, x) != kValid) continue;
      ++errors.valid;
      errors.valid_off_stored +=
          static_cast<CorrespondenceStatus>(stored.status.at<uint8_t>(y, x)) !=
          CorrespondenceStatus::kValid;
      const cv::Vec2f got = flow.flow.at<cv::Vec2f>(y, x);
      const cv::Vec2d want = stored.flow.at<cv::Vec2d>(y, x);
      errors.max_stored = std::max({errors.max_stored,
                                    std::abs(got[0] - want[0]),
                                    std::abs(got[1] - want[1])});
      if (static_cast<CorrespondenceStatus>(exact.status.at<uint8_t>(y, x)) !=
          CorrespondenceStatus::kValid) {
        continue;
      }
      ++errors.compared;
      const cv::Vec2d e = exact.flow.at<cv::Vec2d>(y, x);
      const double bound =
          std::max(cv::norm(nearer.flow.at<cv::Vec2d>(y, x) - want),
                   cv::norm(farther.flow.at<cv::Vec2d>(y, x) - want)) +
          1e-4;
      const double error = std::hypot(got[0] - e[0], got[1] - e[1]);
      errors.max_exact = std::max(errors.max_exact, error);
      errors.max_excess = std::max(errors.max_excess, error - bound);
    }
  }
  return errors;
}

}  // namespace panconvert::testing
