#include "readers/tartanair.h"

#include "core/depth_flow.h"
#include "core/disparity.h"
#include "core/pair_selection.h"
#include "core/pose.h"
#include "formats/array.h"
#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/npy.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <map>
#include <regex>
#include <set>
#include <stdexcept>
#include <system_error>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr std::string_view kDataset = "tartanair";

// castacks/tartanair_tools data_type.md: one pinhole camera for every image,
// fx = fy = 320, cx = 320, cy = 240, 640 x 480, stereo baseline 0.25 m, so
// disparity = 80 / depth. The authors' flow generator
// (processing/flow_generate) projects pixel (column j, row i) with
// x = (j - 320) / 320, i.e. cx = 320 in the integer-centre convention of
// DESIGN.md §2, which is how K0/K1 are recorded.
constexpr int kWidth = 640;
constexpr int kHeight = 480;
constexpr double kFocal = 320.0;
constexpr double kCx = 320.0;
constexpr double kCy = 240.0;
constexpr double kBaseline = 0.25;

// Mask codes of flow/<a>_<b>_mask.npy, from the generator that wrote them
// (tartanair_tools processing/flow_generate/flow_and_warping_error.py:
// CROSS_OCC = 1, SELF_OCC = 10, OUT_OF_FOV = 100, 0 elsewhere).
constexpr uint8_t kMaskValid = 0;
constexpr uint8_t kMaskCrossOcclusion = 1;
constexpr uint8_t kMaskSelfOcclusion = 10;
constexpr uint8_t kMaskOutOfView = 100;

// The sky sphere: rendered depth without a hit is written as this (finite)
// value, as Unreal's sky in TartanAir (data_type.md: "e.g. 10000").
constexpr float kSkyDepth = 10000.0f;

// Extracted archives nest trajectories a few levels below the root
// (<root>/<env>/<env>/<Easy|Hard>/<PNNN>); deeper folders are not searched.
constexpr int kMaxSearchDepth = 6;

constexpr const char* kValidRuleMask =
    "flow/<a>_<b>_mask.npy == 0 (1 = occluded by another surface, 10 = "
    "self-occlusion, 100 = out of view or behind the camera, as "
    "tartanair_tools flow_and_warping_error.py writes them); finite; |u|, "
    "|v| < flow_bound_px";
constexpr const char* kValidRuleNoMask =
    "no mask file: invalid where the target is out of view by the authors' "
    "test (round(x + u), round(y + v) outside the image), occlusions are not "
    "marked; finite; |u|, |v| < flow_bound_px";
constexpr const char* kValidRuleStereo =
    "d = 80 / depth (fx 320 px x baseline 0.25 m, planar depth in metres): "
    "valid where depth is finite and > 0 and 0 < d < flow_bound_px (sky at "
    "~10000 m "
    "gives d ~ 0.008 px, kept: geometrically right); the target may be "
    "occluded or out of view in the other image";

constexpr const char* kValidRulePosed =
    "posed (left camera): depth_left + pose_left.txt (c2w, NED) -> flow by "
    "reprojection; invalid where depth0 is not finite or <= 0, the point is "
    "behind camera 1 or out of view, or the target depth_left disagrees by "
    "more than 1 % (occlusion; moving objects are not modelled)";

// Relative depth tolerance of the posed occlusion test: rendered depth
// (DESIGN.md §2).
constexpr double kPosedOcclusionThreshold = 0.01;

enum class PairKind { kFlow, kLeftToRight, kRightToLeft, kPosed };

struct TartanAirEntry {
  PlannedSample planned;
  PairKind kind = PairKind::kFlow;
  std::string split;  // "Easy" / "Hard"
  SourcePath image0, image1;
  SourcePath flow, mask;      // kFlow; mask empty when the file is absent
  SourcePath depth;           // stereo and posed: depth of img0's camera
  SourcePath depth1;          // posed: depth of img1's camera
  Rigid3d cam1_from_cam0;     // posed
  double covisibility = 0.0;  // posed: pair selection score
  std::string reverse_key;
};

struct Trajectory {
  fs::path dir;
  std::string env, split, name;  // split canonical: "Easy" / "Hard"
};

std::string Lowercase(std::string text) {
  for (char& c : text) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return text;
}

// Trajectory folders are found by content (a folder holding image_left/), not
// by depth. Symlinked folders are not followed (a link could lead out of the
// root or into a cycle).
std::vector<Trajectory> FindTrajectories(const fs::path& root) {
  std::vector<fs::path> found;
  if (IsDirectory(root / "image_left")) {
    found.push_back(root);
  } else {
    std::error_code error;
    fs::recursive_directory_iterator it(
        root, fs::directory_options::none, error);
    if (error) throw FileError(root, "cannot list folder: " + error.message());
    for (const fs::recursive_directory_iterator end; it != end;
         it.increment(error)) {
      if (error) {
        throw FileError(it->path(), "cannot list folder: " + error.message());
      }
      std::error_code status_error;
      const fs::file_status status = it->symlink_status(status_error);
      if (status_error || !fs::is_directory(status)) {
        it.disable_recursion_pending();
        continue;
      }
      if (IsDirectory(it->path() / "image_left")) {
        found.push_back(it->path());
        it.disable_recursion_pending();
      } else if (it.depth() + 1 >= kMaxSearchDepth) {
        it.disable_recursion_pending();
      }
    }
    if (error) throw FileError(root, "cannot list folder: " + error.message());
  }
  std::vector<Trajectory> trajectories;
  for (const fs::path& dir : found) {
    // The names come from the absolute path, so a root that is itself a
    // trajectory (or an Easy/ folder) still knows its environment.
    const fs::path absolute = fs::absolute(dir).lexically_normal();
    Trajectory t;
    t.dir = dir;
    t.name = absolute.filename().string();
    const std::string difficulty =
        Lowercase(absolute.parent_path().filename().string());
    t.env = absolute.parent_path().parent_path().filename().string();
    if (difficulty == "easy") {
      t.split = "Easy";
    } else if (difficulty == "hard") {
      t.split = "Hard";
    } else {
      throw FileError(dir,
                      "trajectory folder is not inside an Easy/ or Hard/ "
                      "folder (TartanAir layout <ENV>/<Easy|Hard>/<PNNN>/)");
    }
    if (t.env.empty()) {
      throw FileError(dir,
                      "trajectory folder has no environment folder above "
                      "its Easy/ or Hard/ folder");
    }
    trajectories.push_back(std::move(t));
  }
  std::sort(trajectories.begin(),
            trajectories.end(),
            [](const Trajectory& a, const Trajectory& b) {
              return a.dir.generic_string() < b.dir.generic_string();
            });
  return trajectories;
}

// Frame pairs of flow/<a>_<b>_flow.npy, sorted by name.
std::vector<std::pair<std::string, std::string>> ListFlowPairs(
    const fs::path& flow_dir) {
  static const std::regex pattern("([0-9]+)_([0-9]+)_flow\\.npy");
  std::vector<std::pair<std::string, std::string>> pairs;
  for (const fs::path& path : ListDirectory(flow_dir)) {
    std::smatch match;
    const std::string name = path.filename().string();
    if (std::regex_match(name, match, pattern)) {
      pairs.emplace_back(match[1].str(), match[2].str());
    }
  }
  return pairs;
}

// Frames of depth_<side>/<f>_<side>_depth.npy, sorted.
std::vector<std::string> ListDepthFrames(const fs::path& depth_dir,
                                         const std::string& side) {
  const std::regex pattern("([0-9]+)_" + side + "_depth\\.npy");
  std::vector<std::string> frames;
  for (const fs::path& path : ListDirectory(depth_dir)) {
    std::smatch match;
    const std::string name = path.filename().string();
    if (std::regex_match(name, match, pattern)) frames.push_back(match[1]);
  }
  return frames;
}

std::string TrajectoryKeyPrefix(const Trajectory& t) {
  return std::string(kDataset) + "_" + t.env + "_" + t.split + "_" + t.name;
}

cv::Mat ReadFlowArray(const fs::path& path) {
  const Array array = ReadNpy(path);
  if (array.shape.size() != 3 || array.shape[2] != 2) {
    throw FileError(path,
                    "TartanAir flow must be an (H, W, 2) array, found " +
                        array.ShapeString());
  }
  if (DTypeKind(array.dtype) != 'f') {
    throw FileError(path,
                    "TartanAir flow must be a float array, found " +
                        std::string(DTypeName(array.dtype)));
  }
  return ArrayToMat(array, path, CV_32F);
}

// valid = 255 where mask == 0; every other code listed by the generator is
// invalid, anything else is a corrupt or foreign file.
cv::Mat ReadMaskValid(const fs::path& path, const cv::Size& size) {
  const Array array = ReadNpy(path);
  if (array.shape.size() != 2) {
    throw FileError(path,
                    "TartanAir flow mask must be an (H, W) array, found " +
                        array.ShapeString());
  }
  if (array.dtype != DType::kUInt8) {
    throw FileError(path,
                    "TartanAir flow mask must be uint8, found " +
                        std::string(DTypeName(array.dtype)));
  }
  if (array.shape[0] != size.height || array.shape[1] != size.width) {
    throw FileError(path,
                    "flow mask is " + array.ShapeString() +
                        " but the flow is " + std::to_string(size.height) +
                        "x" + std::to_string(size.width));
  }
  cv::Mat valid(size, CV_8UC1);
  const uint8_t* code = array.data.data();
  for (int y = 0; y < size.height; ++y) {
    uint8_t* out = valid.ptr<uint8_t>(y);
    for (int x = 0; x < size.width; ++x, ++code) {
      if (*code != kMaskValid && *code != kMaskCrossOcclusion &&
          *code != kMaskSelfOcclusion && *code != kMaskOutOfView) {
        throw FileError(path,
                        "flow mask value " + std::to_string(*code) + " at (" +
                            std::to_string(x) + ", " + std::to_string(y) +
                            ") is not one of 0, 1, 10, 100");
      }
      out[x] = *code == kMaskValid ? kValid : kInvalid;
    }
  }
  return valid;
}

// Without a mask file only the authors' out-of-view test can be applied:
// is_valid_ind rounds the target (Python round: half to even, as nearbyint).
cv::Mat OutOfViewValid(const cv::Mat& flow) {
  cv::Mat valid(flow.size(), CV_8UC1);
  for (int y = 0; y < flow.rows; ++y) {
    const cv::Vec2f* f = flow.ptr<cv::Vec2f>(y);
    uint8_t* out = valid.ptr<uint8_t>(y);
    for (int x = 0; x < flow.cols; ++x) {
      const double tx = std::nearbyint(x + static_cast<double>(f[x][0]));
      const double ty = std::nearbyint(y + static_cast<double>(f[x][1]));
      const bool in_view =
          tx >= 0 && tx < flow.cols && ty >= 0 && ty < flow.rows;
      out[x] = in_view ? kValid : kInvalid;
    }
  }
  return valid;
}

cv::Mat ReadDepthArray(const fs::path& path) {
  const Array array = ReadNpy(path);
  if (array.shape.size() != 2) {
    throw FileError(path,
                    "TartanAir depth must be an (H, W) array, found " +
                        array.ShapeString());
  }
  // data_type.md calls the depth "16-bit"; the files are float32. Any float
  // width is read as its header says.
  if (DTypeKind(array.dtype) != 'f') {
    throw FileError(path,
                    "TartanAir depth must be a float array, found " +
                        std::string(DTypeName(array.dtype)));
  }
  return ArrayToMat(array, path, CV_64F);
}

PinholeCamera TartanAirCamera() {
  PinholeCamera camera;
  camera.width = kWidth;
  camera.height = kHeight;
  camera.fx = kFocal;
  camera.fy = kFocal;
  camera.cx = kCx;
  camera.cy = kCy;
  return camera;
}

nlohmann::json IntrinsicsJson() {
  return CameraMatrixJson(kFocal, kFocal, kCx, kCy);
}

class TartanAirSource : public EntrySampleSource<TartanAirEntry> {
 public:
  TartanAirSource(fs::path root,
                  std::vector<TartanAirEntry> entries,
                  nlohmann::json byte_options)
      : EntrySampleSource(std::move(entries), std::move(byte_options)),
        root_(std::move(root)) {}

 protected:
  Sample ConvertEntry(const TartanAirEntry& entry) const override {
    const SampleImage image0 = ReadSampleImage(entry.image0);
    const SampleImage image1 = ReadSampleImage(entry.image1);
    Sample sample;
    sample.key = entry.planned.key;
    std::string rule;
    nlohmann::json extra;
    if (entry.kind == PairKind::kFlow) {
      sample.flow.flow = ReadFlowArray(entry.flow);
      if (entry.mask.empty()) {
        sample.flow.valid = OutOfViewValid(sample.flow.flow);
        rule = kValidRuleNoMask;
        extra["flow_mask"] = "absent";
      } else {
        sample.flow.valid = ReadMaskValid(entry.mask, sample.flow.flow.size());
        rule = kValidRuleMask;
        extra["flow_mask"] = "mask.npy";
      }
      extra["camera"] = "left";
    } else if (entry.kind == PairKind::kPosed) {
      const cv::Mat depth0 = ReadDepthArray(entry.depth);
      const cv::Mat depth1 = ReadDepthArray(entry.depth1);
      const Camera camera = TartanAirCamera();
      DepthToFlowOptions flow_options;
      flow_options.occlusion_threshold = kPosedOcclusionThreshold;
      if (depth0.size() != cv::Size(kWidth, kHeight)) {
        throw FileError(entry.depth, "TartanAir depth must be 640x480");
      }
      if (depth1.size() != cv::Size(kWidth, kHeight)) {
        throw FileError(entry.depth1, "TartanAir depth must be 640x480");
      }
      sample.flow = DepthPoseToFlow(camera,
                                    depth0,
                                    camera,
                                    entry.cam1_from_cam0,
                                    DepthKind::kPlanarZ,
                                    depth1,
                                    flow_options)
                        .flow;
      rule = kValidRulePosed;
      extra["camera"] = "left";
      extra["T_10"] = PoseMatrixJson(entry.cam1_from_cam0);
      extra["depth_unit"] = "m";
      extra["pose_unit"] = "m";
      extra["depth_kind"] = "planar_z";
      extra["covisibility"] = entry.covisibility;
      extra["occlusion_threshold"] = kPosedOcclusionThreshold;
    } else {
      const cv::Mat depth = ReadDepthArray(entry.depth);
      cv::Mat disparity(depth.size(), CV_64FC1);
      for (int y = 0; y < depth.rows; ++y) {
        const double* z = depth.ptr<double>(y);
        double* d = disparity.ptr<double>(y);
        // No disparity where the depth is not positive (NaN compares false);
        // infinite depth gives d = 0, which DisparityToFlow marks invalid.
        for (int x = 0; x < depth.cols; ++x) {
          d[x] = z[x] > 0.0 ? kFocal * kBaseline / z[x]
                            : std::numeric_limits<double>::quiet_NaN();
        }
      }
      const bool left = entry.kind == PairKind::kLeftToRight;
      sample.flow = DisparityToFlow(
          disparity, left ? StereoReference::kLeft : StereoReference::kRight);
      rule = kValidRuleStereo;
      extra["camera"] = left ? "left" : "right";
      extra["reference"] = left ? "left" : "right";
      extra["baseline"] = kBaseline;
      extra["focal_px"] = kFocal;
      extra["disparity_source"] = "depth";
      extra["depth_unit"] = "m";
    }
    const std::string what = RelativeToRoot(root_, entry.image0);
    CheckSameSize(image0.size, sample.flow.flow.size(), what);
    CheckSameSize(image1.size,
                  sample.flow.flow.size(),
                  RelativeToRoot(root_, entry.image1));
    FinalizeFlowField(sample.flow);
    sample.image0 = image0.bytes;
    sample.image1 = image1.bytes;
    sample.image0_ext = image0.ext;
    sample.image1_ext = image1.ext;
    sample.meta = BaseSampleMeta(entry.planned,
                                 entry.split,
                                 entry.reverse_key,
                                 image0.size,
                                 image1.size,
                                 rule);
    for (auto it = extra.begin(); it != extra.end(); ++it) {
      sample.meta[it.key()] = it.value();
    }
    sample.meta["camera_model"] = "pinhole";
    sample.meta["K0"] = IntrinsicsJson();
    sample.meta["K1"] = IntrinsicsJson();
    return sample;
  }

 private:
  fs::path root_;
};

// Posed pairs of one trajectory's left camera, both directions: frames with
// an image, a depth map and a pose line, scored and selected by
// SelectPosedPairs (reads each depth map once, downsampled).
void AppendPosedEntries(const fs::path& root,
                        const Trajectory& t,
                        const std::string& prefix,
                        uint64_t estimated_bytes,
                        std::vector<TartanAirEntry>& entries) {
  const fs::path pose_path = t.dir / "pose_left.txt";
  std::vector<std::string> frames;
  for (const std::string& f : ListDepthFrames(t.dir / "depth_left", "left")) {
    if (IsRegularFile(t.dir / "image_left" / (f + "_left.png"))) {
      frames.push_back(f);
    }
  }
  PlannedSample base;
  base.dataset = std::string(kDataset);
  base.task = TaskKind::kPosed;
  base.estimated_bytes = estimated_bytes;
  std::vector<Rigid3d> cam_from_world;
  try {
    const std::vector<TartanAirPose> poses = ReadTartanAirPoses(pose_path);
    for (const std::string& f : frames) {
      const size_t index = std::stoul(f);
      if (index >= poses.size()) {
        throw FileError(pose_path,
                        "has " + std::to_string(poses.size()) +
                            " poses but frame " + f + " has a depth map");
      }
      cam_from_world.push_back(poses[index].CamFromWorld());
    }
  } catch (const FileError& e) {
    // No poses, no posed pair of this trajectory: one reject stands for them.
    PlannedSample planned = base;
    planned.key = MakeSampleKey(prefix + "_posed_unreadable");
    planned.source_paths = {RelativeToRoot(root, pose_path)};
    AppendPlanningRejects(
        entries,
        {PlanningReject(std::move(planned),
                        e,
                        "every posed pair of " + prefix + " (" +
                            std::to_string(frames.size()) +
                            " frames) is dropped: its pairs cannot be known "
                            "without the poses, so this one reject stands "
                            "for them")});
    return;
  }
  const Camera camera = TartanAirCamera();
  auto depth_path = [&](int i) {
    return t.dir / "depth_left" / (frames[i] + "_left_depth.npy");
  };
  const PosedPairSelection selection = SelectPosedPairsOfReadableViews(
      static_cast<int>(frames.size()), [&](int i) {
        return PosedView{camera,
                         cam_from_world[i],
                         ReadDepthArray(depth_path(i)),
                         DepthKind::kPlanarZ};
      });
  for (const ScoredPair& pair : selection.pairs) {
    const std::string& a = frames[pair.frame0];
    const std::string& b = frames[pair.frame1];
    const std::string key_ab = MakeSampleKey(prefix + "_posed_" + a + "_" + b);
    const std::string key_ba = MakeSampleKey(prefix + "_posed_" + b + "_" + a);
    for (const bool forward : {true, false}) {
      const int i0 = forward ? pair.frame0 : pair.frame1;
      const int i1 = forward ? pair.frame1 : pair.frame0;
      TartanAirEntry e;
      e.kind = PairKind::kPosed;
      e.split = t.split;
      e.image0 = t.dir / "image_left" / (frames[i0] + "_left.png");
      e.image1 = t.dir / "image_left" / (frames[i1] + "_left.png");
      e.depth = depth_path(i0);
      e.depth1 = depth_path(i1);
      e.cam1_from_cam0 = cam_from_world[i1] * cam_from_world[i0].Inverse();
      e.covisibility = pair.covisibility;
      e.planned.key = forward ? key_ab : key_ba;
      e.reverse_key = forward ? key_ba : key_ab;
      e.planned.dataset = std::string(kDataset);
      e.planned.task = TaskKind::kPosed;
      e.planned.source_paths = {RelativeToRoot(root, e.image0),
                                RelativeToRoot(root, e.image1),
                                RelativeToRoot(root, e.depth),
                                RelativeToRoot(root, e.depth1),
                                RelativeToRoot(root, pose_path)};
      e.planned.estimated_bytes = estimated_bytes;
      entries.push_back(std::move(e));
    }
  }
  AppendPlanningRejects(entries,
                        DroppedViewRejects(selection,
                                           base,
                                           root,
                                           prefix + "_posed_",
                                           static_cast<int>(frames.size()),
                                           [&](int i) { return frames[i]; }));
}

std::unique_ptr<SampleSource> OpenTartanAir(const ReaderOptions& options) {
  CheckDatasetRoot(options.root, kDataset);
  const DatasetReader& reader = TartanAirReader();
  CheckChoice(kDataset, "split", options.split, reader.splits);
  CheckChoice(kDataset, "pass", options.pass, reader.passes);
  CheckChoice(kDataset, "camera", options.camera, reader.cameras);
  const fs::path& root = options.root;
  const std::vector<Trajectory> trajectories = FindTrajectories(root);
  if (trajectories.empty()) {
    throw FileError(root,
                    "holds no TartanAir trajectory folder (a folder with "
                    "image_left/) within " +
                        std::to_string(kMaxSearchDepth) + " levels");
  }
  std::map<std::string, fs::path> seen;  // key prefix -> folder
  const bool want_left = options.camera.empty() || options.camera == "left";
  const bool want_right = options.camera.empty() || options.camera == "right";
  const uint64_t flow_bytes = uint64_t{kWidth} * kHeight * 9 + 1200000;
  std::vector<TartanAirEntry> entries;
  for (const Trajectory& t : trajectories) {
    if (!options.split.empty() && options.split != t.split) continue;
    const std::string prefix = TrajectoryKeyPrefix(t);
    const auto [previous, inserted] =
        seen.emplace(MakeSampleKey(prefix), t.dir);
    if (!inserted) {
      throw FileError(t.dir,
                      "is the same trajectory (" + prefix + ") as " +
                          previous->second.string() +
                          "; keep one copy under the root");
    }
    auto relative = [&](const fs::path& path) {
      return RelativeToRoot(root, path);
    };
    // Temporal flow: left camera only, as shipped.
    const fs::path flow_dir = t.dir / "flow";
    if (options.WantsTask(TaskKind::kFlow) && want_left &&
        IsDirectory(flow_dir)) {
      const auto pairs = ListFlowPairs(flow_dir);
      const std::set<std::pair<std::string, std::string>> shipped(pairs.begin(),
                                                                  pairs.end());
      for (const auto& [a, b] : pairs) {
        TartanAirEntry e;
        e.kind = PairKind::kFlow;
        e.split = t.split;
        e.image0 = t.dir / "image_left" / (a + "_left.png");
        e.image1 = t.dir / "image_left" / (b + "_left.png");
        e.flow = flow_dir / (a + "_" + b + "_flow.npy");
        const fs::path mask = flow_dir / (a + "_" + b + "_mask.npy");
        if (IsRegularFile(mask)) e.mask = mask;
        e.planned.key = MakeSampleKey(prefix + "_" + a + "_" + b);
        e.planned.dataset = std::string(kDataset);
        e.planned.task = TaskKind::kFlow;
        e.planned.source_paths = {
            relative(e.image0), relative(e.image1), relative(e.flow)};
        if (!e.mask.empty()) e.planned.source_paths.push_back(relative(mask));
        e.planned.estimated_bytes = flow_bytes;
        if (shipped.count({b, a}) > 0) {
          e.reverse_key = MakeSampleKey(prefix + "_" + b + "_" + a);
        }
        entries.push_back(std::move(e));
      }
    }
    // Posed pairs of the left camera: depth_left + pose_left.txt, chosen by
    // covisibility (core/pair_selection.h defaults, DESIGN.md §5).
    if (options.WantsTask(TaskKind::kPosed) && want_left &&
        IsDirectory(t.dir / "depth_left") &&
        IsRegularFile(t.dir / "pose_left.txt")) {
      AppendPosedEntries(root, t, prefix, flow_bytes, entries);
    }
    // Stereo from depth, both references, where both image folders exist.
    if (!options.WantsTask(TaskKind::kStereo) ||
        !IsDirectory(t.dir / "image_left") ||
        !IsDirectory(t.dir / "image_right")) {
      continue;
    }
    std::set<std::string> left_frames, right_frames;
    if (IsDirectory(t.dir / "depth_left")) {
      for (const std::string& f : ListDepthFrames(t.dir / "depth_left", "left"))
        left_frames.insert(f);
    }
    if (IsDirectory(t.dir / "depth_right")) {
      for (const std::string& f :
           ListDepthFrames(t.dir / "depth_right", "right"))
        right_frames.insert(f);
    }
    std::set<std::string> frames = left_frames;
    frames.insert(right_frames.begin(), right_frames.end());
    for (const std::string& f : frames) {
      const fs::path left_image = t.dir / "image_left" / (f + "_left.png");
      const fs::path right_image = t.dir / "image_right" / (f + "_right.png");
      const std::string l2r = MakeSampleKey(prefix + "_" + f + "_l2r");
      const std::string r2l = MakeSampleKey(prefix + "_" + f + "_r2l");
      const bool has_left = left_frames.count(f) > 0;
      const bool has_right = right_frames.count(f) > 0;
      for (const bool left : {true, false}) {
        if (left ? !(has_left && want_left) : !(has_right && want_right)) {
          continue;
        }
        TartanAirEntry e;
        e.kind = left ? PairKind::kLeftToRight : PairKind::kRightToLeft;
        e.split = t.split;
        e.image0 = left ? left_image : right_image;
        e.image1 = left ? right_image : left_image;
        e.depth = left ? t.dir / "depth_left" / (f + "_left_depth.npy")
                       : t.dir / "depth_right" / (f + "_right_depth.npy");
        e.planned.key = left ? l2r : r2l;
        e.planned.dataset = std::string(kDataset);
        e.planned.task = TaskKind::kStereo;
        e.planned.source_paths = {
            relative(e.image0), relative(e.image1), relative(e.depth)};
        e.planned.estimated_bytes = flow_bytes;
        if (has_left && has_right) e.reverse_key = left ? r2l : l2r;
        entries.push_back(std::move(e));
      }
    }
  }
  if (entries.empty()) {
    throw FileError(root,
                    "holds no TartanAir sample for the selected tasks, split "
                    "and camera (flow needs flow/*_flow.npy; stereo needs "
                    "image_left/, image_right/ and depth_<side>/)");
  }
  ApplyLimit(entries, options.limit);
  nlohmann::json tasks = nlohmann::json::array();
  for (const TaskKind kind :
       {TaskKind::kFlow, TaskKind::kStereo, TaskKind::kPosed}) {
    if (options.WantsTask(kind)) tasks.push_back(TaskKindName(kind));
  }
  const PairSelectionOptions selection;
  nlohmann::json byte_options = {
      {"tasks", tasks},
      {"split", options.split},
      {"camera", options.camera},
      {"posed",
       {{"window", selection.window},
        {"min_covisibility", selection.min_covisibility},
        {"max_covisibility", selection.max_covisibility},
        {"pairs_per_frame", selection.pairs_per_frame},
        {"occlusion_threshold", kPosedOcclusionThreshold}}},
  };
  return std::make_unique<TartanAirSource>(
      root, std::move(entries), std::move(byte_options));
}

// ---------------------------------------------------------------------------
// Synthetic generator.

// One pose line: position and scalar-last orientation of the camera in the
// world frame (c2w) with NED camera axes, printed as numpy.savetxt does.
std::string PoseLine(const Rigid3d& cam_from_world) {
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  // X_opencv = S X_ned, so world_from_ned = world_from_opencv * S.
  const Matrix3d rotation =
      world_from_cam.rotation * OpenCVFromCameraAxes(CameraAxes::kNED);
  const Eigen::Quaterniond q(rotation);
  const double values[7] = {world_from_cam.translation.x(),
                            world_from_cam.translation.y(),
                            world_from_cam.translation.z(),
                            q.x(),
                            q.y(),
                            q.z(),
                            q.w()};
  std::string line;
  char buffer[64];
  for (int i = 0; i < 7; ++i) {
    std::snprintf(buffer, sizeof(buffer), "%.18e", values[i]);
    if (i > 0) line += ' ';
    line += buffer;
  }
  return line + "\n";
}

void WriteText(const fs::path& path, const std::string& text) {
  WriteFileBytes(path, AsBytes(text));
}

void WriteDepth(const fs::path& path, const cv::Mat& rendered_depth) {
  cv::Mat depth = rendered_depth.clone();
  for (int y = 0; y < depth.rows; ++y) {
    float* z = depth.ptr<float>(y);
    for (int x = 0; x < depth.cols; ++x) {
      if (!std::isfinite(z[x])) z[x] = kSkyDepth;
    }
  }
  WriteNpy(path, ArrayFromMat(depth));
}

std::string Frame(int f) {
  char buffer[16];
  std::snprintf(buffer, sizeof(buffer), "%06d", f);
  return buffer;
}

}  // namespace

SynthTrajectoryOptions TartanAirSynthMotion() {
  SynthTrajectoryOptions motion;
  motion.step = 0.25;
  motion.turn_degrees = 2.0;
  return motion;
}

namespace {

void SynthTartanAir(const SynthOptions& options) {
  if (options.sequences < 1 || options.frames < 2) {
    throw std::invalid_argument(
        "synth tartanair needs at least 1 sequence and 2 frames");
  }
  const Scene scene = MakeSynthScene(options.seed);
  PinholeCamera camera;
  camera.width = kWidth;
  camera.height = kHeight;
  camera.fx = camera.fy = kFocal;
  camera.cx = kCx;
  camera.cy = kCy;
  SynthFrames frames_written(options,
                             static_cast<uint64_t>(options.sequences) *
                                 static_cast<uint64_t>(options.frames));
  for (int s = 0; s < options.sequences; ++s) {
    // Even sequences go to Easy/, odd ones to Hard/, so both splits exist.
    const fs::path dir = options.out / "raycastdemo" /
                         (s % 2 == 0 ? "Easy" : "Hard") /
                         ("P" + Frame(s / 2).substr(3));
    for (const char* sub :
         {"image_left", "image_right", "depth_left", "depth_right", "flow"}) {
      fs::create_directories(dir / sub);
    }
    // Steps of 0.25 m and 2 degrees: flows of tens of pixels as in
    // TartanAir, and frames far enough apart that posed pairs have
    // covisibility inside the default range [0.4, 0.95].
    const std::vector<Rigid3d> poses = SynthTrajectory(
        options.seed, s, options.frames, TartanAirSynthMotion());
    std::string pose_left, pose_right;
    std::vector<RayCastCamera> lefts;
    for (int f = 0; f < options.frames; ++f) {
      StereoRig rig;
      rig.camera = camera;
      rig.left_from_world = poses[f];
      rig.baseline = kBaseline;
      const RayCastCamera left = rig.Left();
      const RayCastCamera right = rig.Right();
      const RenderResult left_render = Render(scene, left);
      const RenderResult right_render = Render(scene, right);
      const std::string name = Frame(f);
      WriteFileBytes(dir / "image_left" / (name + "_left.png"),
                     EncodePng(left_render.image));
      WriteFileBytes(dir / "image_right" / (name + "_right.png"),
                     EncodePng(right_render.image));
      WriteDepth(dir / "depth_left" / (name + "_left_depth.npy"),
                 left_render.depth);
      WriteDepth(dir / "depth_right" / (name + "_right_depth.npy"),
                 right_render.depth);
      pose_left += PoseLine(left.cam_from_world());
      pose_right += PoseLine(right.cam_from_world());
      lefts.push_back(left);
      frames_written.Written();
    }
    WriteText(dir / "pose_left.txt", pose_left);
    WriteText(dir / "pose_right.txt", pose_right);
    // Flow i -> i + 1 of the left camera: dense geometric flow wherever the
    // surface point lies in front of camera 1 (TartanAir computes it from
    // depth and pose everywhere), and the mask codes of the authors'
    // generator for what it marks.
    for (int f = 0; f + 1 < options.frames; ++f) {
      const CorrespondenceResult gt =
          Correspondence(scene, lefts[f], lefts[f + 1]);
      cv::Mat flow;
      gt.flow.convertTo(flow, CV_32FC2);
      cv::Mat mask(flow.size(), CV_8UC1);
      for (int y = 0; y < mask.rows; ++y) {
        const uint8_t* status = gt.status.ptr<uint8_t>(y);
        uint8_t* code = mask.ptr<uint8_t>(y);
        for (int x = 0; x < mask.cols; ++x) {
          switch (static_cast<CorrespondenceStatus>(status[x])) {
            case CorrespondenceStatus::kValid:
              code[x] = kMaskValid;
              break;
            case CorrespondenceStatus::kOccluded:
              code[x] = kMaskCrossOcclusion;
              break;
            default:  // out of view, behind camera 1, no surface
              code[x] = kMaskOutOfView;
              break;
          }
        }
      }
      const std::string base = Frame(f) + "_" + Frame(f + 1);
      WriteNpy(dir / "flow" / (base + "_flow.npy"), ArrayFromMat(flow));
      WriteNpy(dir / "flow" / (base + "_mask.npy"), ArrayFromMat(mask));
    }
  }
}

}  // namespace

const DatasetReader& TartanAirReader() {
  static const DatasetReader reader{
      OpenTartanAir,
      SynthTartanAir,
      {"Easy", "Hard"},
      {},
      {"left", "right"},
      "docs/datasets/tartanair.md",
      {TaskKind::kFlow, TaskKind::kStereo, TaskKind::kPosed}};
  return reader;
}

}  // namespace panconvert
