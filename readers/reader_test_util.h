#pragma once

// Test helpers of the reader tests. First the pieces every dataset reader's
// test repeats (opening the reader under some choices, a synthetic tree to
// damage, the independent parses of the shipped formats, comparing a
// conversion with what the dataset stores and with the shards written from
// it), then the synthetic trees shared by the tests of one binary, and
// files read while planning that become planned rejects (reader.h,
// PlanningReject) instead of errors of open().

#include "core/camera.h"
#include "core/depth_flow.h"
#include "core/types.h"
#include "formats/binary_io.h"
#include "formats/file_error.h"
#include "formats/shard_reader.h"
#include "formats/test_util.h"
#include "pipeline/shard_pipeline.h"
#include "readers/reader.h"
#include "synth/ray_caster.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <system_error>
#include <unistd.h>
#include <utility>
#include <vector>

namespace panconvert::testing {

// ---------------------------------------------------------------------------
// Shared by the dataset readers' tests.

// The command line's choices beside the root, set by name: a reader's test
// opens its reader under many combinations of them, and a positional list
// of empty strings hides which one a call sets.
struct Choices {
  Choices& Split(std::string value) {
    split = std::move(value);
    return *this;
  }
  Choices& Pass(std::string value) {
    pass = std::move(value);
    return *this;
  }
  Choices& Camera(std::string value) {
    camera = std::move(value);
    return *this;
  }
  Choices& Tasks(std::set<TaskKind> value) {
    tasks = std::move(value);
    return *this;
  }
  Choices& Limit(uint64_t value) {
    limit = value;
    return *this;
  }
  std::string split, pass, camera;
  std::set<TaskKind> tasks;
  uint64_t limit = 0;
};

// `reader` opened on `root` under `choices` (what `panconvert <dataset>
// --root ROOT --split ... --limit N` opens).
inline std::unique_ptr<SampleSource> OpenReader(
    const Reader& reader,
    const std::filesystem::path& root,
    const Choices& choices = {}) {
  ReaderOptions options;
  options.root = root;
  options.split = choices.split;
  options.pass = choices.pass;
  options.camera = choices.camera;
  options.tasks = choices.tasks;
  options.limit = choices.limit;
  return reader.Open(options);
}

// OpenReader bound to one reader, called like a function: a reader's test
// opens its own reader under many choices. The reader is looked up when
// called (the registry's readers are function-local statics).
class ReaderOpener {
 public:
  constexpr explicit ReaderOpener(const Reader& (*reader)())
      : reader_(reader) {}
  std::unique_ptr<SampleSource> operator()(const std::filesystem::path& root,
                                           const Choices& choices = {}) const {
    return OpenReader(reader_(), root, choices);
  }

 private:
  const Reader& (*reader_)();
};

// A fresh, empty folder under the temporary directory, for trees made
// outside a test (a suite's set-up) or shared by the tests of a suite.
inline std::filesystem::path FreshTempDir(const std::string& name) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("panconvert_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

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

// A copy at `dest` (created; its parents too) of the reader's synthetic tree
// for `seed`, `frames` and `sequences`, rendered once per test binary: tests
// damage and extend their trees, and rendering is most of their time.
inline std::filesystem::path CopyOfSynthTree(const Reader& reader,
                                             const std::filesystem::path& dest,
                                             uint64_t seed,
                                             int frames,
                                             int sequences = 1) {
  const std::string name =
      std::string(reader.name()) + "_seed" + std::to_string(seed) + "_frames" +
      std::to_string(frames) + "_sequences" + std::to_string(sequences);
  const std::filesystem::path& tree =
      CachedSynthTree(name, [&](const std::filesystem::path& dir) {
        SynthOptions synth;
        synth.out = dir;
        synth.seed = seed;
        synth.frames = frames;
        synth.sequences = sequences;
        reader.Synth(synth);
      });
  std::filesystem::create_directories(dest.parent_path());
  std::filesystem::copy(tree, dest, std::filesystem::copy_options::recursive);
  return dest;
}

// The keys `source` enumerates, in order.
inline std::vector<std::string> KeysOf(const SampleSource& source) {
  std::vector<std::string> keys;
  for (size_t i = 0; i < source.NumSamples(); ++i) {
    keys.push_back(source.Describe(i).key);
  }
  return keys;
}

// --limit N keeps the first N samples of the enumeration (the conformance
// suite converts under a limit but does not check what it keeps).
inline void ExpectLimitKeepsTheFirst(const Reader& reader,
                                     const std::filesystem::path& root,
                                     uint64_t limit) {
  std::vector<std::string> first = KeysOf(*OpenReader(reader, root));
  ASSERT_GT(first.size(), limit);
  first.resize(limit);
  EXPECT_EQ(KeysOf(*OpenReader(reader, root, Choices().Limit(limit))), first);
}

// A --tasks set that adds a task the reader does not emit to one it emits is
// an error too, and its own tasks select every sample: the conformance suite
// asks for each task the reader does not emit alone.
inline void ExpectTasksBesideEmittedRejected(
    const Reader& reader, const std::filesystem::path& root) {
  const std::vector<TaskKind>& emitted = reader.spec().tasks;
  for (TaskKind task : {TaskKind::kFlow, TaskKind::kStereo, TaskKind::kPosed}) {
    if (std::find(emitted.begin(), emitted.end(), task) != emitted.end()) {
      continue;
    }
    for (TaskKind own : emitted) {
      EXPECT_THROW(OpenReader(reader, root, Choices().Tasks({own, task})),
                   std::invalid_argument)
          << TaskKindName(own) << " + " << TaskKindName(task);
    }
  }
  EXPECT_EQ(
      KeysOf(*OpenReader(
          reader, root, Choices().Tasks({emitted.begin(), emitted.end()}))),
      KeysOf(*OpenReader(reader, root)));
}

// The samples of `source` that read `file` (a source path as Describe lists
// it): each must be a FileError naming the file. Returns how many there are,
// so that a test can say which samples a missing file takes with it.
inline size_t ExpectReadersOfFileFail(const SampleSource& source,
                                      const std::string& file) {
  size_t reading = 0;
  for (size_t i = 0; i < source.NumSamples(); ++i) {
    const std::vector<std::string> paths = source.Describe(i).source_paths;
    if (std::find(paths.begin(), paths.end(), file) == paths.end()) continue;
    ++reading;
    ExpectFileError([&] { source.Convert(i); }, file, "");
  }
  return reading;
}

// Removes `file` (a source path relative to `root`) and expects the samples
// that read it to stay enumerated (a sample is found by any of its files),
// each a FileError naming the file. Returns how many samples read it. The
// conformance suite removes the first sample's first file and checks only
// that some reject names it.
inline size_t ExpectRemovedFileRejectsItsReaders(
    const Reader& reader,
    const std::filesystem::path& root,
    const std::string& file) {
  const std::vector<std::string> keys = KeysOf(*OpenReader(reader, root));
  EXPECT_TRUE(std::filesystem::remove(root / file)) << file;
  const std::unique_ptr<SampleSource> without = OpenReader(reader, root);
  EXPECT_EQ(KeysOf(*without), keys) << "without " << file;
  return ExpectReadersOfFileFail(*without, file);
}

// A copy of `field` with FinalizeFlowField applied.
inline FlowField FinalizedCopy(const FlowField& field) {
  FlowField finalized{field.flow.clone(), field.valid.clone()};
  FinalizeFlowField(finalized);
  return finalized;
}

// A field a reader marks final (SampleParts::flow_final): FinalizeFlowField
// must change no bit of its flow or mask and invalidate nothing.
inline void ExpectFinalizeChangesNothing(const FlowField& field,
                                         const std::string& what) {
  const FlowField finalized = FinalizedCopy(field);
  EXPECT_EQ(std::memcmp(field.flow.data,
                        finalized.flow.data,
                        field.flow.total() * field.flow.elemSize()),
            0)
      << what;
  EXPECT_EQ(cv::countNonZero(field.valid != finalized.valid), 0) << what;
  EXPECT_EQ(finalized.bound_invalidated, 0u) << what;
}

// True where the ray caster found a surface whose point lies in front of the
// other camera (in view, out of view or occluded): where a dense ground
// truth is defined.
inline bool HitsSurface(uint8_t status) {
  const auto s = static_cast<CorrespondenceStatus>(status);
  return s == CorrespondenceStatus::kValid ||
         s == CorrespondenceStatus::kOutOfView ||
         s == CorrespondenceStatus::kOccluded;
}

// An independent PFM parse ("Pf" one channel or "PF" three, W H, negative
// scale = little-endian, rows bottom-to-top), top row first; empty when the
// file is not such a PFM. Not formats/pfm.cc: the oracle of the readers'.
inline cv::Mat ParsePfmIndependently(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string magic;
  int w = 0, h = 0;
  double scale = 0.0;
  in >> magic >> w >> h >> scale;
  in.get();  // the single whitespace byte after the scale
  if ((magic != "Pf" && magic != "PF") || scale >= 0.0 || w <= 0 || h <= 0) {
    return {};
  }
  const int channels = magic == "PF" ? 3 : 1;
  cv::Mat data(h, w, CV_32FC(channels));
  for (int y = h - 1; y >= 0; --y) {
    in.read(reinterpret_cast<char*>(data.ptr<float>(y)), 4ll * w * channels);
  }
  if (!in) return {};
  return data;
}

// An independent .flo parse ("PIEH", int32 W and H, then float32 (u, v)
// pairs, little-endian), empty when the file is not such a .flo. Not
// formats/flo.cc: the oracle of the readers'.
inline cv::Mat ParseFloIndependently(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  char tag[4] = {};
  int32_t w = 0, h = 0;
  in.read(tag, 4);
  in.read(reinterpret_cast<char*>(&w), 4);
  in.read(reinterpret_cast<char*>(&h), 4);
  if (!in || std::memcmp(tag, "PIEH", 4) != 0 || w <= 0 || h <= 0 ||
      w > 10000 || h > 10000) {
    return {};
  }
  cv::Mat flow(h, w, CV_32FC2);
  in.read(reinterpret_cast<char*>(flow.data), 8ll * w * h);
  if (!in) return {};
  return flow;
}

// Encoded image bytes (a sample's image0 / image1) decoded as stored.
inline cv::Mat DecodeImageBytes(const Bytes& bytes) {
  return cv::imdecode(cv::Mat(1,
                              static_cast<int>(bytes.size()),
                              CV_8UC1,
                              const_cast<uint8_t*>(bytes.data())),
                      cv::IMREAD_UNCHANGED);
}

// How a converted stereo sample agrees with the disparity map the dataset
// stores (parsed by the test) and with the exact ray-cast flow: the flow must
// be (-d, 0) for a left reference and (+d, 0) for a right one, bit for bit,
// and valid exactly where `stored_valid(d)`. The stereo readers share this
// rule and differ in the format of d and in which d they call valid.
struct DisparityAgreement {
  int mismatches = 0;            // pixels breaking the rule
  int valid = 0;                 // pixels valid in the conversion
  int stored_invalid = 0;        // pixels whose stored d is not valid
  double max_exact_error = 0.0;  // max |u - exact u| over valid pixels
};

// `exact_flow`: CV_64FC2 of the exact geometry, or empty for real data.
inline DisparityAgreement CompareWithStoredDisparity(
    const FlowField& converted,
    const cv::Mat& stored,
    const cv::Mat& exact_flow,
    bool left_reference,
    const std::function<bool(float)>& stored_valid) {
  DisparityAgreement agreement;
  for (int y = 0; y < stored.rows; ++y) {
    for (int x = 0; x < stored.cols; ++x) {
      const float d = stored.at<float>(y, x);
      const bool ok = converted.valid.at<uint8_t>(y, x) == kValid;
      const cv::Vec2f f = converted.flow.at<cv::Vec2f>(y, x);
      if (!stored_valid(d)) ++agreement.stored_invalid;
      if (ok != stored_valid(d)) ++agreement.mismatches;
      if (!ok) continue;
      ++agreement.valid;
      if (f[0] != (left_reference ? -d : d) || f[1] != 0.0f) {
        ++agreement.mismatches;
      }
      if (exact_flow.empty()) continue;
      agreement.max_exact_error =
          std::max(agreement.max_exact_error,
                   std::abs(f[0] - exact_flow.at<cv::Vec2d>(y, x)[0]));
    }
  }
  return agreement;
}

// Converts every sample of `source` into tar shards at `out` (failing on the
// first error) and returns the pipeline's summary.
inline PipelineSummary ConvertToShards(const SampleSource& source,
                                       const std::filesystem::path& out,
                                       int threads = 2) {
  PipelineOptions pipeline;
  pipeline.out_dir = out;
  pipeline.threads = threads;
  pipeline.on_error = OnError::kFail;
  return RunShardPipeline(source, pipeline);
}

inline bool SameBits(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && a.isContinuous() &&
         b.isContinuous() &&
         std::memcmp(a.data, b.data, a.total() * a.elemSize()) == 0;
}

// Converts `source` into shards at `out` (every sample written, none
// rejected) and expects every sample to read back as converted: the same
// image bytes, flow and validity bit for bit, and every field of its JSON
// (the shards may add fields). Returns the pipeline's summary.
inline PipelineSummary ConvertAndReadBack(const SampleSource& source,
                                          const std::filesystem::path& out,
                                          int threads = 2) {
  const PipelineSummary summary = ConvertToShards(source, out, threads);
  EXPECT_EQ(summary.written_samples, source.NumSamples());
  EXPECT_EQ(summary.rejected_samples, 0u);
  const ShardDataset shards(out);
  EXPECT_EQ(shards.size(), source.NumSamples());
  for (size_t i = 0; i < source.NumSamples(); ++i) {
    const Sample direct = source.Convert(i);
    if (!shards.Contains(direct.key)) {
      ADD_FAILURE() << direct.key << " is not in the shards";
      continue;
    }
    const Sample back = shards.GetSample(direct.key);
    EXPECT_EQ(back.image0, direct.image0) << direct.key;
    EXPECT_EQ(back.image1, direct.image1) << direct.key;
    EXPECT_EQ(back.image0_ext, direct.image0_ext) << direct.key;
    EXPECT_TRUE(SameBits(back.flow.flow, direct.flow.flow)) << direct.key;
    EXPECT_TRUE(SameBits(back.flow.valid, direct.flow.valid)) << direct.key;
    for (const auto& [field, value] : direct.meta.items()) {
      EXPECT_EQ(back.meta[field], value) << direct.key << " " << field;
    }
  }
  return summary;
}

// ---------------------------------------------------------------------------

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
// KITTI 2): each hands every test a copy of one synthetic tree
// (CopyOfSynthTree) and removes the test's folder afterwards (the copies are
// tens of MB).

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
