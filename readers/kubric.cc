#include "readers/kubric.h"

#include "core/depth_flow.h"
#include "core/pair_selection.h"
#include "core/pose.h"
#include "formats/file_error.h"
#include "formats/float_tiff.h"
#include "formats/image.h"
#include "formats/json_metadata.h"
#include "formats/png16.h"
#include "readers/kubric_camera.h"
#include "readers/kubric_tfds.h"
#include "readers/posed_conversion.h"
#include "synth/kubric.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <regex>
#include <set>
#include <stdexcept>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr std::string_view kDataset = "kubric";

// --pass values: how the unit of the stored flow is decided.
constexpr std::string_view kPassAuto = "auto";
constexpr std::string_view kPassPixels = "pixels";
constexpr std::string_view kPassNormalized = "normalized";

// Unit detection from data_ranges.json (largest |min|, |max| of both
// directions). Normalised image units (kubric commit 4e92fba, 2021-09-06,
// divided delta_row by H and delta_col by W; 47609db, 2022-02-16, removed
// it) reach 1 only for motion of a whole image per frame; pixel renders stay
// below 4 px only when the whole video is almost static. In between the unit
// cannot be told and the reader asks for --pass.
constexpr double kNormalizedMaxRange = 1.0;
constexpr double kPixelMinRange = 4.0;

// Blender writes 1e10 as the z of pixels without a surface, which Kubric's
// z_to_depth scales by >= 1 (kubric/renderer/blender_utils.py comment);
// anything this far is "no surface", never a real distance.
constexpr float kBackgroundDistance = 1e9f;

// Rendered depth (DESIGN.md §2).
constexpr double kPosedOcclusionThreshold = 0.01;

constexpr const char* kValidRuleFlow =
    "Kubric flow is dense (Blender vector pass, every pixel): valid except "
    "where depth_<img0 frame>.tiff is not finite or >= 1e9 (Blender's "
    "background: no surface; applied when the depth file exists); finite; "
    "|u|, |v| < flow_bound_px";
constexpr const char* kValidRulePosed =
    "posed: depth_*.tiff (Euclidean distance) + metadata.json camera "
    "(c2w, Blender axes) -> flow by reprojection; invalid where distance0 is "
    "not finite, <= 0 or >= 1e9 (background), the point is behind camera 1 "
    "or out of view, or the target distance disagrees by more than 1 % "
    "(occlusion); moving objects are NOT modelled (static scene assumed)";

constexpr PosedFlowRule kPosedRule{DepthKind::kRayDistance,
                                   kPosedOcclusionThreshold,
                                   kValidRulePosed,
                                   "scene units (m)",
                                   "scene units (m)"};

enum class FlowUnit { kPixels, kNormalized };
enum class PairKind { kForward, kBackward, kPosed };

struct KubricEntry {
  PlannedSample planned;
  PairKind kind = PairKind::kForward;
  SourcePath image0, image1;
  SourcePath flow;    // forward / backward
  KubricRange range;  // of `flow`
  FlowUnit unit = FlowUnit::kPixels;
  std::string unit_source;    // how the unit was decided
  SourcePath depth0, depth1;  // depth of img0's (and img1's) frame; may be
                              // empty for flow when not shipped
  std::optional<KubricCamera> camera;  // intrinsics for K0/K1 when known
  Rigid3d cam1_from_cam0;              // posed
  double covisibility = 0.0;           // posed
  std::string reverse_key;
  // The TFDS form: the video's record and the frames of the pair (image0's
  // and image1's); the paths above stay empty.
  std::shared_ptr<const KubricTfdsSpec> tfds_spec;
  std::shared_ptr<const KubricTfdsRecord> tfds_record;
  int frame0 = 0, frame1 = 0;
};

struct Video {
  fs::path dir;
  std::string name;
};

std::string Frame(int f) {
  char buffer[16];
  std::snprintf(buffer, sizeof(buffer), "%05d", f);
  return buffer;
}

fs::path RgbaPath(const fs::path& dir, int f) {
  return dir / ("rgba_" + Frame(f) + ".png");
}
fs::path DepthPath(const fs::path& dir, int f) {
  return dir / ("depth_" + Frame(f) + ".tiff");
}
fs::path ForwardFlowPath(const fs::path& dir, int f) {
  return dir / ("forward_flow_" + Frame(f) + ".png");
}
fs::path BackwardFlowPath(const fs::path& dir, int f) {
  return dir / ("backward_flow_" + Frame(f) + ".png");
}

// Frame numbers of a video: those of any of its per-frame files
// (rgba_, forward_flow_, backward_flow_NNNNN.png, depth_NNNNN.tiff), sorted,
// so that a frame whose image is missing is still planned and its samples
// become rejects naming the image.
std::vector<int> ListFrames(const fs::path& dir) {
  static const std::regex pattern(
      "(?:rgba|forward_flow|backward_flow)_([0-9]{5,9})\\.png|"
      "depth_([0-9]{5,9})\\.tiff");
  std::set<int> frames;
  for (const fs::path& path : ListDirectory(dir)) {
    std::smatch match;
    const std::string name = path.filename().string();
    if (std::regex_match(name, match, pattern)) {
      frames.insert(std::stoi(match[match[1].matched ? 1 : 2].str()));
    }
  }
  return {frames.begin(), frames.end()};
}

// A video folder holds rgba_NNNNN.png frames.
bool IsVideoDir(const fs::path& dir) {
  static const std::regex pattern("rgba_[0-9]{5,9}\\.png");
  if (!IsDirectory(dir)) return false;
  const std::vector<fs::path> images = ListDirectory(
      dir,
      [](const std::string& name) { return std::regex_match(name, pattern); });
  return !images.empty();
}

// The root is one video folder, or holds video folders (ptlflow's
// KubricDataset layout: <root>/<video>/rgba_*.png).
std::vector<Video> FindVideos(const fs::path& root) {
  std::vector<Video> videos;
  if (IsVideoDir(root)) {
    videos.push_back(
        {root, fs::absolute(root).lexically_normal().filename().string()});
    return videos;
  }
  for (const fs::path& dir : ListDirectory(root)) {
    if (IsVideoDir(dir)) videos.push_back({dir, dir.filename().string()});
  }
  return videos;
}

// Largest |min|, |max| of the flow ranges of a video.
double LargestRange(const std::map<std::string, KubricRange>& ranges) {
  double largest = 0.0;
  for (const char* name : {"forward_flow", "backward_flow"}) {
    const auto it = ranges.find(name);
    if (it == ranges.end()) continue;
    largest =
        std::max({largest, std::abs(it->second.min), std::abs(it->second.max)});
  }
  return largest;
}

FlowUnit DecideFlowUnit(const std::map<std::string, KubricRange>& ranges,
                        const fs::path& ranges_path,
                        const std::string& pass,
                        std::string& source) {
  if (pass == kPassPixels) {
    source = "--pass pixels";
    return FlowUnit::kPixels;
  }
  if (pass == kPassNormalized) {
    source = "--pass normalized";
    return FlowUnit::kNormalized;
  }
  const double largest = LargestRange(ranges);
  char text[64];
  std::snprintf(text, sizeof(text), "%.6g", largest);
  if (largest == 0.0 || largest >= kPixelMinRange) {
    source = std::string("data_ranges.json: largest |flow| ") + text +
             " >= 4 (pixels)";
    return FlowUnit::kPixels;
  }
  if (largest <= kNormalizedMaxRange) {
    source = std::string("data_ranges.json: largest |flow| ") + text +
             " <= 1 (normalised image units)";
    return FlowUnit::kNormalized;
  }
  throw FileError(ranges_path,
                  std::string("flow ranges reach |") + text +
                      "|: between 1 (normalised image units, Kubric renders "
                      "of 2021-09-06 .. 2022-02-16) and 4 (pixels) the flow "
                      "unit cannot be told from the ranges; say it with "
                      "--pass pixels or --pass normalized");
}

// depth_NNNNN.tiff as float32 distance; the background (>= 1e9) and
// non-finite values become NaN (no surface).
cv::Mat ReadKubricDistance(const fs::path& path, const cv::Size& size) {
  const Bytes bytes = ReadFileBytes(path);
  const cv::Size stored = Float32TiffSize(bytes, path);
  if (stored != size) {
    throw FileError(path,
                    "depth is " + std::to_string(stored.width) + "x" +
                        std::to_string(stored.height) + " but the image is " +
                        std::to_string(size.width) + "x" +
                        std::to_string(size.height));
  }
  cv::Mat depth = DecodeFloat32Tiff(bytes, path, size);
  for (int y = 0; y < depth.rows; ++y) {
    float* d = depth.ptr<float>(y);
    for (int x = 0; x < depth.cols; ++x) {
      if (!std::isfinite(d[x]) || d[x] >= kBackgroundDistance) {
        d[x] = std::numeric_limits<float>::quiet_NaN();
      }
    }
  }
  return depth;
}

cv::Size ImageSize(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  const ImageHeader header = CheckImage(bytes, path);
  return {header.width, header.height};
}

// The size of a video's images: its first readable frame's, so that a
// damaged frame rejects only the samples that read it. Throws the first
// frame's FileError when no frame is readable.
cv::Size VideoImageSize(const fs::path& dir, const std::vector<int>& frames) {
  std::optional<FileError> first_error;
  for (const int frame : frames) {
    try {
      return ImageSize(RgbaPath(dir, frame));
    } catch (const FileError& e) {
      if (!first_error) first_error = e;
    }
  }
  throw first_error.value_or(FileError(dir, "holds no rgba_*.png frame"));
}

uint64_t EstimatedBytes(const cv::Size& size) {
  return uint64_t(size.width) * size.height * (2 * 4 + 9) + 20000;
}

void AppendPosedEntries(const fs::path& root,
                        const Video& video,
                        const std::vector<int>& frames,
                        const KubricCamera& kubric_camera,
                        const cv::Size& size,
                        std::vector<KubricEntry>& entries) {
  const fs::path metadata = video.dir / "metadata.json";
  std::vector<int> posed;  // frames with an image, a depth and a pose
  for (const int f : frames) {
    if (f < static_cast<int>(kubric_camera.cam_from_world.size()) &&
        IsRegularFile(DepthPath(video.dir, f))) {
      posed.push_back(f);
    }
  }
  const PinholeCamera camera = PixelCamera(kubric_camera, size);
  PosedSequence sequence;
  sequence.num_views = static_cast<int>(posed.size());
  sequence.load_view = [&](int i) {
    return PosedView{camera,
                     kubric_camera.cam_from_world[posed[i]],
                     ReadKubricDistance(DepthPath(video.dir, posed[i]), size),
                     DepthKind::kRayDistance};
  };
  sequence.view_name = [&](int i) { return Frame(posed[i]); };
  sequence.key_prefix = std::string(kDataset) + "_" + video.name + "_posed_";
  sequence.root = root;
  sequence.reject_base.task = TaskKind::kPosed;
  sequence.reject_base.group = video.name;
  sequence.reject_base.estimated_bytes = EstimatedBytes(size);
  AppendPosedPairEntries(
      sequence,
      [&](int i0, int i1) {
        const int f0 = posed[i0];
        const int f1 = posed[i1];
        KubricEntry e;
        e.kind = PairKind::kPosed;
        e.image0 = RgbaPath(video.dir, f0);
        e.image1 = RgbaPath(video.dir, f1);
        e.depth0 = DepthPath(video.dir, f0);
        e.depth1 = DepthPath(video.dir, f1);
        e.camera = kubric_camera;
        e.cam1_from_cam0 = kubric_camera.cam_from_world[f1] *
                           kubric_camera.cam_from_world[f0].Inverse();
        e.planned.task = TaskKind::kPosed;
        e.planned.source_paths = {RelativeToRoot(root, e.image0),
                                  RelativeToRoot(root, e.image1),
                                  RelativeToRoot(root, e.depth0),
                                  RelativeToRoot(root, e.depth1),
                                  RelativeToRoot(root, metadata)};
        e.planned.group = video.name;
        e.planned.estimated_bytes = EstimatedBytes(size);
        return e;
      },
      entries);
}

// The files every sample of a video shares, read once: an unreadable one
// turns the samples that need it into rejects naming it, not the run into a
// stop.
struct VideoShared {
  cv::Size size;
  std::optional<KubricCamera> camera;
  // The camera, the image size or a legacy render (RefuseLegacyRender).
  std::optional<FileError> camera_error;
};

// Renders older than google-research/kubric 866c37d (2021-09-06) wrote
// data_ranges.json through utils.write_image_dict, which recorded the range
// of every float layer ("uv" and "normal" too; later writers record the flow
// ranges only). Their flow is Blender's raw (-delta_col, delta_row) (the
// format change 4e92fba came after) and their depth Blender's z (8689f6e,
// 2021-09-07, made it the distance): refused rather than read wrong.
void RefuseLegacyRender(const fs::path& ranges_path) {
  if (!IsRegularFile(ranges_path)) return;
  std::map<std::string, KubricRange> ranges;
  try {
    ranges = ReadKubricDataRanges(ranges_path);
  } catch (const FileError&) {
    return;  // the flow pairs, which need the file, report it
  }
  for (const char* layer : {"uv", "normal"}) {
    if (ranges.count(layer) == 0) continue;
    throw FileError(
        ranges_path,
        std::string("holds a \"") + layer +
            "\" range: a Kubric render older than the flow format change "
            "of 2021-09-06 (google-research/kubric 4e92fba), whose flow "
            "PNGs hold Blender's raw (-delta_col, delta_row) and whose depth "
            "is Blender's z, not the distance; not read (re-render with a "
            "current Kubric)");
  }
}

VideoShared ReadVideoShared(const Video& video,
                            const std::vector<int>& frames) {
  VideoShared shared;
  try {
    RefuseLegacyRender(video.dir / "data_ranges.json");
    shared.size = VideoImageSize(video.dir, frames);
    const fs::path metadata = video.dir / "metadata.json";
    if (IsRegularFile(metadata)) shared.camera = ReadKubricCamera(metadata);
  } catch (const FileError& e) {
    shared.camera_error = e;
    shared.camera.reset();
  }
  return shared;
}

// The flow unit and ranges of a video's data_ranges.json; `error` set (when
// not already) when it cannot be read or decided.
struct VideoFlowRanges {
  std::map<std::string, KubricRange> ranges;
  FlowUnit unit{};
  std::string unit_source;
};

VideoFlowRanges ReadVideoFlowRanges(const fs::path& ranges_path,
                                    const std::string& pass,
                                    std::optional<FileError>& error) {
  VideoFlowRanges out;
  try {
    out.ranges = ReadKubricDataRanges(ranges_path);
    out.unit = DecideFlowUnit(out.ranges, ranges_path, pass, out.unit_source);
  } catch (const FileError& e) {
    if (!error) error = e;
  }
  return out;
}

// Consecutive frames: forward_flow_t (t -> t+1) and backward_flow_(t+1)
// negated (t+1 -> t). The last forward and first backward files point at
// frames outside the video and are not used.
std::vector<std::pair<int, int>> ConsecutiveFrames(
    const std::vector<int>& frames) {
  std::vector<std::pair<int, int>> consecutive;
  for (size_t i = 0; i + 1 < frames.size(); ++i) {
    if (frames[i + 1] == frames[i] + 1) {
      consecutive.emplace_back(frames[i], frames[i + 1]);
    }
  }
  return consecutive;
}

// The flow entry of consecutive frames a, b: forward (a -> b,
// forward_flow_a) or backward (b -> a, backward_flow_b); its files and the
// depth of img0's frame when shipped.
KubricEntry FlowEntry(const fs::path& root,
                      const Video& video,
                      int a,
                      int b,
                      bool forward,
                      const fs::path& ranges_path) {
  auto relative = [&](const fs::path& path) {
    return RelativeToRoot(root, path);
  };
  KubricEntry e;
  e.kind = forward ? PairKind::kForward : PairKind::kBackward;
  const int f0 = forward ? a : b;
  const int f1 = forward ? b : a;
  e.image0 = RgbaPath(video.dir, f0);
  e.image1 = RgbaPath(video.dir, f1);
  e.flow =
      forward ? ForwardFlowPath(video.dir, a) : BackwardFlowPath(video.dir, b);
  if (IsRegularFile(DepthPath(video.dir, f0))) {
    e.depth0 = DepthPath(video.dir, f0);
  }
  e.planned.task = TaskKind::kFlow;
  e.planned.source_paths = {relative(e.image0),
                            relative(e.image1),
                            relative(e.flow),
                            relative(ranges_path)};
  if (!e.depth0.empty()) {
    e.planned.source_paths.push_back(relative(e.depth0));
  }
  e.planned.group = video.name;
  return e;
}

// The flow entries of one video (rejects naming the shared file that
// cannot be read).
void AppendFlowEntries(const fs::path& root,
                       const Video& video,
                       const std::vector<int>& frames,
                       const VideoShared& shared,
                       const std::string& pass,
                       std::vector<KubricEntry>& entries) {
  const std::vector<std::pair<int, int>> consecutive =
      ConsecutiveFrames(frames);
  bool any_flow = false;
  for (const auto& [a, b] : consecutive) {
    any_flow = any_flow || IsRegularFile(ForwardFlowPath(video.dir, a)) ||
               IsRegularFile(BackwardFlowPath(video.dir, b));
  }
  if (!any_flow) return;
  const fs::path ranges_path = video.dir / "data_ranges.json";
  std::optional<FileError> flow_error = shared.camera_error;
  const VideoFlowRanges ranges =
      ReadVideoFlowRanges(ranges_path, pass, flow_error);
  auto range_of = [&](const char* name) {
    const auto it = ranges.ranges.find(name);
    if (it == ranges.ranges.end()) {
      if (!flow_error) {
        flow_error =
            FileError(ranges_path,
                      std::string("has no \"") + name + "\" range but " + name +
                          "_*.png files exist");
      }
      return KubricRange();
    }
    return it->second;
  };
  const std::string prefix = std::string(kDataset) + "_" + video.name;
  const size_t first_flow = entries.size();
  for (const auto& [a, b] : consecutive) {
    const bool has_forward = IsRegularFile(ForwardFlowPath(video.dir, a));
    const bool has_backward = IsRegularFile(BackwardFlowPath(video.dir, b));
    const std::string key_ab =
        MakeSampleKey(prefix + "_" + Frame(a) + "_" + Frame(b));
    const std::string key_ba =
        MakeSampleKey(prefix + "_" + Frame(b) + "_" + Frame(a));
    for (const bool forward : {true, false}) {
      if (forward ? !has_forward : !has_backward) continue;
      KubricEntry e = FlowEntry(root, video, a, b, forward, ranges_path);
      e.range = range_of(forward ? "forward_flow" : "backward_flow");
      e.unit = ranges.unit;
      e.unit_source = ranges.unit_source;
      e.camera = shared.camera;
      e.planned.key = forward ? key_ab : key_ba;
      if (forward ? has_backward : has_forward) {
        e.reverse_key = forward ? key_ba : key_ab;
      }
      e.planned.estimated_bytes = EstimatedBytes(shared.size);
      entries.push_back(std::move(e));
    }
  }
  if (flow_error) {
    RejectEntriesFrom(entries,
                      first_flow,
                      *flow_error,
                      SourcePathForReject(root, flow_error->path()),
                      "every flow pair of " + video.name + " needs it");
  }
}

// The posed entries of one video, or the one reject that stands for them
// when its camera cannot be read.
void AppendPosedOrReject(const ReaderOptions& options,
                         const Video& video,
                         const std::vector<int>& frames,
                         const VideoShared& shared,
                         std::vector<KubricEntry>& entries) {
  const fs::path& root = options.root;
  if (shared.camera_error) {
    PlannedSample planned;
    planned.key = MakeSampleKey(std::string(kDataset) + "_" + video.name +
                                "_posed_unreadable");
    planned.task = TaskKind::kPosed;
    planned.group = video.name;
    planned.source_paths = {
        SourcePathForReject(root, shared.camera_error->path())};
    AppendPlanningRejects(
        entries,
        {PlanningReject(std::move(planned),
                        *shared.camera_error,
                        "every posed pair of " + video.name +
                            " is dropped: its pairs cannot be known "
                            "without it, so this one reject stands for "
                            "them")});
    return;
  }
  if (!shared.camera) {
    if (options.tasks.count(TaskKind::kPosed) > 0) {
      throw FileError(video.dir / "metadata.json",
                      "not found: posed pairs need the camera of "
                      "metadata.json");
    }
    return;
  }
  AppendPosedEntries(root, video, frames, *shared.camera, shared.size, entries);
}

// Invalid where the distance says there is no surface (NaN).
void MaskNoSurface(const cv::Mat& distance, FlowField& field) {
  for (int y = 0; y < distance.rows; ++y) {
    const float* d = distance.ptr<float>(y);
    uint8_t* v = field.valid.ptr<uint8_t>(y);
    for (int x = 0; x < distance.cols; ++x) {
      if (std::isnan(d[x])) v[x] = kInvalid;
    }
  }
}

// Stored (delta column, delta row) -> pixels; the backward file holds the
// motion t-1 -> t, so t -> t-1 is its negation (kubric#152). Invalid where
// depth0 (when shipped) has no surface.
FlowField ReadPairFlow(const KubricEntry& entry, const cv::Size& size) {
  FlowField field = ReadKubricFlowPng(entry.flow, entry.range);
  CheckSameSize(size, field.flow.size(), entry.planned.source_paths.at(2));
  const double su = entry.unit == FlowUnit::kNormalized ? size.width : 1.0;
  const double sv = entry.unit == FlowUnit::kNormalized ? size.height : 1.0;
  const double sign = entry.kind == PairKind::kBackward ? -1.0 : 1.0;
  for (int y = 0; y < field.flow.rows; ++y) {
    cv::Vec2f* f = field.flow.ptr<cv::Vec2f>(y);
    for (int x = 0; x < field.flow.cols; ++x) {
      f[x] = cv::Vec2f(static_cast<float>(sign * su * f[x][0]),
                       static_cast<float>(sign * sv * f[x][1]));
    }
  }
  if (!entry.depth0.empty()) {
    MaskNoSurface(ReadKubricDistance(entry.depth0, size), field);
  }
  return field;
}

// Posed flow of img0 -> img1 from their distance maps (NaN = no surface).
void ConvertPosedFrom(const KubricEntry& entry,
                      const cv::Size& size,
                      const cv::Mat& depth0,
                      const cv::Mat& depth1,
                      SampleParts& parts) {
  const PinholeCamera camera = PixelCamera(*entry.camera, size);
  ReprojectPosedPair({camera, camera, entry.cam1_from_cam0},
                     depth0,
                     depth1,
                     kPosedRule,
                     parts);
  json& meta = parts.meta;
  meta["covisibility"] = entry.covisibility;
  meta["dynamic_objects"] = "not masked";
}

void ConvertPosed(const KubricEntry& entry,
                  const cv::Size& size,
                  SampleParts& parts) {
  ConvertPosedFrom(entry,
                   size,
                   ReadKubricDistance(entry.depth0, size),
                   ReadKubricDistance(entry.depth1, size),
                   parts);
}

void ConvertFlow(const KubricEntry& entry,
                 const cv::Size& size,
                 SampleParts& parts) {
  parts.flow = ReadPairFlow(entry, size);
  parts.valid_rule = kValidRuleFlow;
  const bool forward = entry.kind == PairKind::kForward;
  json& meta = parts.meta;
  meta["direction"] = forward ? "forward" : "backward";
  meta["flow_file"] = forward
                          ? "forward_flow (t -> t+1)"
                          : "negated backward_flow of img0's frame (t+1 -> t)";
  meta["flow_unit_stored"] =
      entry.unit == FlowUnit::kPixels ? "pixels" : "normalized";
  meta["flow_unit_source"] = entry.unit_source;
  meta["flow_range"] = {entry.range.min, entry.range.max};
  meta["background_mask"] = entry.depth0.empty() ? "none" : "depth";
}

// ---- The TFDS form (readers/kubric_tfds.h).

// Ground-truth maps of the downscaled configs are nearest samples taken
// gt_offset_px from the pixel centre while the frames are block averages
// (docs/datasets/kubric.md): a pixel stays valid only where the flow's
// first-order change over that offset, bounded from the neighbour
// differences, stays within this.
constexpr double kSubsampleTolerancePx = 0.25;

constexpr const char* kValidRuleTfdsFlow =
    "Kubric TFDS flow is dense: valid except where the record's depth "
    "(dequantised) is not finite or >= 1e9 (no surface); at downscaled "
    "configs also invalid where |offset| * (largest x + largest y neighbour "
    "difference) > 0.25 px (the sample sits off the pixel centre: motion "
    "boundaries); finite; |u|, |v| < flow_bound_px";

// Neighbour difference of the flow at (x, y) along one axis: the larger of
// the two sides' largest component change.
float NeighbourChange(const cv::Mat& flow, int x, int y, int dx, int dy) {
  const cv::Vec2f c = flow.at<cv::Vec2f>(y, x);
  float change = 0.0f;
  for (const int s : {-1, 1}) {
    const int xn = x + s * dx, yn = y + s * dy;
    if (xn < 0 || yn < 0 || xn >= flow.cols || yn >= flow.rows) continue;
    const cv::Vec2f n = flow.at<cv::Vec2f>(yn, xn);
    change = std::max({change, std::abs(n[0] - c[0]), std::abs(n[1] - c[1])});
  }
  return change;
}

// Pixels whose off-centre sample may carry another surface's motion;
// returns how many were invalidated.
uint64_t MaskSubsampleDiscontinuities(double offset_px, FlowField& field) {
  const double offset = std::abs(offset_px);
  if (offset == 0.0) return 0;
  uint64_t count = 0;
  for (int y = 0; y < field.flow.rows; ++y) {
    uint8_t* v = field.valid.ptr<uint8_t>(y);
    for (int x = 0; x < field.flow.cols; ++x) {
      const double bound = offset * (NeighbourChange(field.flow, x, y, 1, 0) +
                                     NeighbourChange(field.flow, x, y, 0, 1));
      if (bound > kSubsampleTolerancePx && v[x] == kValid) {
        v[x] = kInvalid;
        ++count;
      }
    }
  }
  return count;
}

// One reject standing for the samples of an unreadable shard or record.
KubricEntry TfdsIndexReject(const fs::path& root,
                            const KubricTfdsIndexError& error) {
  std::string key =
      std::string(kDataset) + "_tfds_" + error.shard.filename().string();
  if (error.record >= 0) key += "_record_" + std::to_string(error.record);
  KubricEntry e;
  e.planned.key = MakeSampleKey(key + "_unreadable");
  e.planned.task = TaskKind::kFlow;
  e.planned.group = error.shard.filename().string();
  e.planned.source_paths = {RelativeToRoot(root, error.shard)};
  e.planned = PlanningReject(std::move(e.planned),
                             error.error,
                             error.record >= 0
                                 ? "every sample of this record is dropped"
                                 : "every sample of this shard is dropped: its "
                                   "records cannot be located");
  return e;
}

KubricEntry TfdsEntry(const fs::path& root,
                      const std::shared_ptr<const KubricTfdsSpec>& spec,
                      const std::shared_ptr<const KubricTfdsRecord>& record,
                      PairKind kind,
                      int f0,
                      int f1) {
  KubricEntry e;
  e.kind = kind;
  e.tfds_spec = spec;
  e.tfds_record = record;
  e.frame0 = f0;
  e.frame1 = f1;
  e.planned.task =
      kind == PairKind::kPosed ? TaskKind::kPosed : TaskKind::kFlow;
  e.planned.group = record->video;
  e.planned.source_paths = {RelativeToRoot(root, record->shard)};
  e.planned.estimated_bytes = EstimatedBytes({spec->width, spec->height});
  return e;
}

void AppendTfdsFlowEntries(
    const fs::path& root,
    const std::shared_ptr<const KubricTfdsSpec>& spec,
    const std::shared_ptr<const KubricTfdsRecord>& record,
    std::vector<KubricEntry>& entries) {
  const std::string prefix = std::string(kDataset) + "_" + record->video;
  for (int a = 0; a + 1 < spec->frames; ++a) {
    const int b = a + 1;
    const std::string key_ab =
        MakeSampleKey(prefix + "_" + Frame(a) + "_" + Frame(b));
    const std::string key_ba =
        MakeSampleKey(prefix + "_" + Frame(b) + "_" + Frame(a));
    if (spec->forward_flow) {
      KubricEntry e = TfdsEntry(root, spec, record, PairKind::kForward, a, b);
      e.planned.key = key_ab;
      if (spec->backward_flow) e.reverse_key = key_ba;
      entries.push_back(std::move(e));
    }
    if (spec->backward_flow) {
      KubricEntry e = TfdsEntry(root, spec, record, PairKind::kBackward, b, a);
      e.planned.key = key_ba;
      if (spec->forward_flow) e.reverse_key = key_ab;
      entries.push_back(std::move(e));
    }
  }
}

// Blender's background (z = 1e10) inside the video's depth range leaves
// distances quantised in steps of kilometres: such a record has no usable
// depth for posed pairs.
void CheckPosedDepth(const KubricTfdsVideo& video) {
  if (video.Range("depth").max < kBackgroundDistance) return;
  char step[32];
  std::snprintf(step, sizeof(step), "%.3g", video.DistanceStep());
  throw FileError(video.name(),
                  std::string("metadata/depth_range reaches Blender's "
                              "background (>= 1e9): every distance is "
                              "quantised in steps of ") +
                      step + " scene units, too coarse for posed pairs");
}

void AppendTfdsPosedEntries(
    const ReaderOptions& options,
    const std::shared_ptr<const KubricTfdsSpec>& spec,
    const std::shared_ptr<const KubricTfdsRecord>& record,
    std::vector<KubricEntry>& entries) {
  const fs::path& root = options.root;
  std::shared_ptr<const KubricTfdsVideo> video;
  std::optional<KubricCamera> camera;
  try {
    video = LoadKubricTfdsVideo(*record, *spec);
    CheckPosedDepth(*video);
    camera = video->Camera();
  } catch (const FileError& e) {
    PlannedSample planned;
    planned.key = MakeSampleKey(std::string(kDataset) + "_" + record->video +
                                "_posed_unreadable");
    planned.task = TaskKind::kPosed;
    planned.group = record->video;
    planned.source_paths = {RelativeToRoot(root, record->shard)};
    AppendPlanningRejects(
        entries,
        {PlanningReject(std::move(planned),
                        e,
                        "every posed pair of " + record->video +
                            " is dropped: this one reject stands for them")});
    return;
  }
  const cv::Size size(spec->width, spec->height);
  PosedSequence sequence;
  sequence.num_views = std::min<int>(
      spec->frames, static_cast<int>(camera->cam_from_world.size()));
  sequence.load_view = [&](int i) {
    return PosedView{PixelCamera(*camera, size),
                     camera->cam_from_world[i],
                     video->Distance(i),
                     DepthKind::kRayDistance};
  };
  sequence.view_name = [](int i) { return Frame(i); };
  sequence.key_prefix = std::string(kDataset) + "_" + record->video + "_posed_";
  sequence.root = root;
  sequence.reject_base.task = TaskKind::kPosed;
  sequence.reject_base.group = record->video;
  sequence.reject_base.source_paths = {RelativeToRoot(root, record->shard)};
  sequence.reject_base.estimated_bytes = EstimatedBytes(size);
  AppendPosedPairEntries(
      sequence,
      [&](int f0, int f1) {
        KubricEntry e = TfdsEntry(root, spec, record, PairKind::kPosed, f0, f1);
        e.camera = camera;
        e.cam1_from_cam0 =
            camera->cam_from_world[f1] * camera->cam_from_world[f0].Inverse();
        return e;
      },
      entries);
}

std::vector<KubricEntry> EnumerateTfds(const ReaderOptions& options,
                                       const fs::path& dir) {
  if (!options.pass.empty() && options.pass != kPassAuto) {
    throw std::invalid_argument(
        "--pass does not apply to Kubric's TFDS form: its flow ranges are "
        "pixels of the record's resolution");
  }
  const auto spec =
      std::make_shared<const KubricTfdsSpec>(ReadKubricTfdsSpec(dir));
  if (options.WantsTask(TaskKind::kPosed) &&
      options.tasks.count(TaskKind::kPosed) > 0 &&
      (!spec->depth || !spec->camera)) {
    throw FileError(dir / "features.json",
                    "has no depth and camera features: posed pairs need them");
  }
  const KubricTfdsIndex index = IndexKubricTfdsRecords(*spec);
  std::vector<KubricEntry> entries;
  for (const KubricTfdsIndexError& error : index.errors) {
    entries.push_back(TfdsIndexReject(options.root, error));
  }
  std::map<std::string, fs::path> seen;
  for (const KubricTfdsRecord& r : index.records) {
    const auto record = std::make_shared<const KubricTfdsRecord>(r);
    const std::string where =
        r.shard.string() + " record " + std::to_string(r.entry.index);
    const auto [previous, inserted] =
        seen.emplace(MakeSampleKey(r.video), fs::path(where));
    if (!inserted) {
      throw FileError(r.shard,
                      "record " + std::to_string(r.entry.index) + ": video \"" +
                          r.video + "\" has the same key name as " +
                          previous->second.string());
    }
    if (options.WantsTask(TaskKind::kFlow) &&
        (spec->forward_flow || spec->backward_flow)) {
      AppendTfdsFlowEntries(options.root, spec, record, entries);
    }
    if (options.WantsTask(TaskKind::kPosed) && spec->depth && spec->camera) {
      AppendTfdsPosedEntries(options, spec, record, entries);
    }
  }
  if (entries.empty()) {
    throw FileError(dir, "holds no Kubric TFDS sample for the selected tasks");
  }
  return entries;
}

// The builders store pixel ranges (movi_f.py scales normalised renders by
// 512); a range of more than 8 image sizes per frame is not one: refused
// rather than converted into flow that is invalid everywhere.
void CheckTfdsFlowRange(const KubricTfdsVideo& video,
                        const std::string& field,
                        const KubricRange& range,
                        const KubricTfdsSpec& spec) {
  const double largest = std::max(std::abs(range.min), std::abs(range.max));
  if (largest <= 8.0 * std::max(spec.width, spec.height)) return;
  char text[64];
  std::snprintf(text, sizeof(text), "%.6g", largest);
  throw FileError(video.name(),
                  "metadata/" + field + "_range reaches " + text + " px at " +
                      std::to_string(spec.width) + "x" +
                      std::to_string(spec.height) +
                      ": not a pixel range (a render whose flow was not in "
                      "the units its builder assumed?)");
}

void ConvertTfdsFlow(const KubricEntry& entry,
                     const KubricTfdsVideo& video,
                     SampleParts& parts) {
  const KubricTfdsSpec& spec = *entry.tfds_spec;
  const bool forward = entry.kind == PairKind::kForward;
  const std::string field = forward ? "forward_flow" : "backward_flow";
  // backward_flow[t] is the motion t-1 -> t (kubric#152): t -> t-1 is its
  // negation, at img0's frame.
  parts.flow = video.Flow(field, entry.frame0);
  if (!forward) parts.flow.flow *= -1.0;
  if (spec.depth) MaskNoSurface(video.Distance(entry.frame0), parts.flow);
  const uint64_t off_centre =
      MaskSubsampleDiscontinuities(spec.gt_offset_px, parts.flow);
  parts.valid_rule = kValidRuleTfdsFlow;
  const KubricRange range = video.Range(field);
  CheckTfdsFlowRange(video, field, range, spec);
  json& meta = parts.meta;
  meta["direction"] = forward ? "forward" : "backward";
  meta["flow_file"] = forward ? "forward_flow[t] of the record (t -> t+1)"
                              : "negated backward_flow[t+1] of the record "
                                "(t+1 -> t)";
  meta["flow_unit_stored"] = "pixels";
  meta["flow_unit_source"] =
      "TFDS metadata/" + field + "_range (pixels of the record's resolution)";
  meta["flow_range"] = {range.min, range.max};
  meta["background_mask"] = spec.depth ? "depth" : "none";
  meta["subsample_invalidated"] = off_centre;
}

SampleParts ConvertTfds(const KubricEntry& entry) {
  const KubricTfdsSpec& spec = *entry.tfds_spec;
  const KubricTfdsRecord& record = *entry.tfds_record;
  const std::shared_ptr<const KubricTfdsVideo> video =
      LoadKubricTfdsVideo(record, spec);
  SampleParts parts;
  parts.image0 = video->Frame(entry.frame0);
  parts.image1 = video->Frame(entry.frame1);
  const cv::Size size(spec.width, spec.height);
  if (entry.kind == PairKind::kPosed) {
    ConvertPosedFrom(entry,
                     size,
                     video->Distance(entry.frame0),
                     video->Distance(entry.frame1),
                     parts);
    parts.meta["depth_step"] = video->DistanceStep();
  } else {
    ConvertTfdsFlow(entry, *video, parts);
  }
  parts.split = record.split;
  parts.reverse_key = entry.reverse_key;
  json& meta = parts.meta;
  meta["camera"] = "rgb";
  meta["image_format"] = "the record's encoded RGB frame as shipped";
  meta["tfds"] = {{"dataset", spec.dataset},
                  {"config", spec.config},
                  {"shard", record.shard.filename().string()},
                  {"record", record.entry.index},
                  {"video_name", record.video}};
  meta["gt_subsample"] = {
      {"step", spec.gt_step == 0 ? json("unknown") : json(spec.gt_step)},
      {"offset_px", spec.gt_offset_px}};
  if (spec.camera) {
    const KubricCamera camera = entry.camera ? *entry.camera : video->Camera();
    const PinholeCamera pinhole = PixelCamera(camera, size);
    meta["camera_model"] = "pinhole";
    meta["K0"] =
        CameraMatrixJson(pinhole.fx, pinhole.fy, pinhole.cx, pinhole.cy);
    meta["K1"] = meta["K0"];
  }
  return parts;
}

class Kubric final : public EntryReader<KubricEntry> {
 public:
  Kubric()
      : EntryReader(ReaderSpec{
            .name = kDataset,
            .display_name = "Kubric",
            .role = DatasetRole::kTraining,
            .tasks = {TaskKind::kFlow, TaskKind::kPosed},
            .layout = "MOVi-style exported frames: rgba PNG, uint16 flow PNG "
                      "with data_ranges.json, distance depth, Blender cameras",
            .docs = "docs/datasets/kubric.md",
            .passes = {kPassAuto, kPassPixels, kPassNormalized},
            .synth = &SynthKubric,
        }) {}

 protected:
  std::vector<KubricEntry> Enumerate(
      const ReaderOptions& options) const override;
  SampleParts Convert(const KubricEntry& entry) const override;
  json ByteOptions(const ReaderOptions& options) const override;
};

json Kubric::ByteOptions(const ReaderOptions& options) const {
  return {
      {"tasks", SelectedTaskNames(spec(), options)},
      {"pass", options.pass.empty() ? std::string(kPassAuto) : options.pass},
      {"limit", options.limit},
      {"posed", PosedSelectionByteOptions(kPosedOcclusionThreshold)},
  };
}

std::vector<KubricEntry> Kubric::Enumerate(const ReaderOptions& options) const {
  const fs::path& root = options.root;
  const std::vector<Video> videos = FindVideos(root);
  if (videos.empty()) {
    if (const auto tfds = FindKubricTfdsDir(root)) {
      return EnumerateTfds(options, *tfds);
    }
    throw FileError(root,
                    "holds no Kubric video folder (rgba_NNNNN.png in the root "
                    "or in its sub-folders) and no TFDS data folder "
                    "(features.json and *.tfrecord-* shards)");
  }
  std::vector<KubricEntry> entries;
  std::map<std::string, fs::path> seen;
  for (const Video& video : videos) {
    const auto [previous, inserted] =
        seen.emplace(MakeSampleKey(video.name), video.dir);
    if (!inserted) {
      throw FileError(video.dir,
                      "has the same key name as " + previous->second.string());
    }
    const std::vector<int> frames = ListFrames(video.dir);
    const VideoShared shared = ReadVideoShared(video, frames);
    if (options.WantsTask(TaskKind::kFlow)) {
      AppendFlowEntries(root, video, frames, shared, options.pass, entries);
    }
    if (options.WantsTask(TaskKind::kPosed)) {
      AppendPosedOrReject(options, video, frames, shared, entries);
    }
  }
  if (entries.empty()) {
    throw FileError(root,
                    "holds no Kubric sample for the selected tasks (flow "
                    "needs forward_flow_/backward_flow_*.png of consecutive "
                    "frames; posed needs depth_*.tiff and metadata.json)");
  }
  return entries;
}

SampleParts Kubric::Convert(const KubricEntry& entry) const {
  if (entry.tfds_record) return ConvertTfds(entry);
  SampleParts parts = ReadImagePair(entry.image0, entry.image1);
  // Before the depth maps are read against img0's size, so that a frame of
  // another size is named as such.
  CheckSameSize(
      parts.image1.size, parts.image0.size, entry.planned.source_paths.at(1));
  const cv::Size size = parts.image0.size;
  if (entry.kind == PairKind::kPosed) {
    ConvertPosed(entry, size, parts);
  } else {
    ConvertFlow(entry, size, parts);
  }
  parts.split = "unsplit";
  parts.reverse_key = entry.reverse_key;
  parts.meta["camera"] = "rgba";
  parts.meta["image_format"] = "rgba png (alpha kept as shipped)";
  if (entry.camera) {
    const PinholeCamera camera = PixelCamera(*entry.camera, size);
    parts.meta["camera_model"] = "pinhole";
    parts.meta["K0"] =
        CameraMatrixJson(camera.fx, camera.fy, camera.cx, camera.cy);
    parts.meta["K1"] = parts.meta["K0"];
  }
  return parts;
}

}  // namespace

const Reader& KubricReader() {
  static const Kubric reader;
  return reader;
}

}  // namespace panconvert
