#include "readers/sceneflow.h"

#include "core/depth_flow.h"
#include "core/disparity.h"
#include "core/pair_selection.h"
#include "core/sha256.h"
#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/pfm.h"
#include "synth/synth_scene.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {

namespace fs = std::filesystem;

namespace {

// How a SceneFlow subset nests its scenes below frames_*pass/, disparity/ and
// optical_flow/.
enum class SceneNesting {
  kSplitLetterSequence,  // FlyingThings3D: {TRAIN,TEST}/{A,B,C}/NNNN
  kSceneName,            // Monkaa: <scene>
};

struct SceneFlowLayout {
  std::string_view dataset;  // registry name
  SceneNesting nesting;
  bool has_exclusion_list;  // all_unused_files.txt (FlyingThings3D only)
  // What synth writes: the first frame number of a sequence (FlyingThings3D
  // ships frames 0006-0015, Monkaa starts at 0000).
  int synth_first_frame;
};

constexpr SceneFlowLayout kFlyingThings3D{
    "flyingthings3d", SceneNesting::kSplitLetterSequence, true, 6};
constexpr SceneFlowLayout kMonkaa{"monkaa", SceneNesting::kSceneName, false, 0};

constexpr std::string_view kExclusionListName = "all_unused_files.txt";
constexpr std::string_view kOcclusionFolder = "disparity_occlusions";
constexpr std::string_view kFlowValidRule =
    "u, v finite and |u|, |v| < flow_bound_px (RAFT)";
constexpr std::string_view kStereoValidRule =
    "disparity finite, > 0 and < flow_bound_px (flow (-d, 0) from the left "
    "view, "
    "(+d, 0) from the right); invalid where the optional "
    "disparity_occlusions PNG of img0's view is nonzero";

constexpr std::string_view kPosedValidRule =
    "posed (one camera): depth = 1050 px x 1 unit / disparity (PFM) + "
    "camera_data.txt (c2w, Blender camera axes) -> flow by reprojection; "
    "invalid where the disparity is not finite or <= 0, the point is behind "
    "camera 1 or out of view, or the target depth disagrees by more than 1 % "
    "(occlusion). Moving objects are not modelled: FlyingThings3D objects "
    "and Monkaa characters move, so their posed flow is wrong";
constexpr std::string_view kCameraDataFolder = "camera_data";
constexpr std::string_view kCameraDataName = "camera_data.txt";
// Relative depth tolerance of the posed occlusion test: rendered depth
// (DESIGN.md §2).
constexpr double kPosedOcclusionThreshold = 0.01;

// One scene: its path below frames_<pass>pass/ ("TRAIN/A/0000" or
// "<scene>"), the split it belongs to and the key parts naming it.
struct SceneDir {
  std::string relative;
  std::string split;      // "train" / "test"
  std::string key_parts;  // "train_a_0000" / "<scene>"
};

enum class SampleKind { kTemporalFlow, kStereo, kPosed };

struct SceneFlowEntry {
  PlannedSample planned;
  SampleKind kind = SampleKind::kTemporalFlow;
  std::string split;
  std::string pass;
  std::string scene;   // SceneDir::relative
  std::string camera;  // img0's view: "left" / "right"
  std::string frame0, frame1;
  std::string direction;  // "into_future" / "into_past" (temporal flow)
  SourcePath image0, image1, ground_truth;
  SourcePath occlusion;  // stereo: the view's occlusion map, empty when absent
  SourcePath ground_truth1;   // posed: img1's disparity
  SourcePath camera_data;     // posed: camera_data.txt
  Rigid3d cam1_from_cam0;     // posed
  double covisibility = 0.0;  // posed: pair selection score
  std::string reverse_key;
};

std::string ToLower(std::string text) {
  for (char& c : text) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return text;
}

bool IsDigits(std::string_view text) {
  return !text.empty() && std::all_of(text.begin(), text.end(), [](char c) {
    return c >= '0' && c <= '9';
  });
}

uint64_t FileSizeOrZero(const fs::path& path) {
  std::error_code error;
  const uintmax_t size = fs::file_size(path, error);
  return error ? 0 : static_cast<uint64_t>(size);
}

// Frame `frame` moved by `delta`, zero-padded to the same width ("0015" + 1
// = "0016"); empty when it would become negative or `frame` is not a frame
// number.
std::string NeighbourFrame(const std::string& frame, int delta) {
  // Frame names are short digit strings; a longer one is no frame of ours.
  if (!IsDigits(frame) || frame.size() > 9) return {};
  const long value = std::stol(frame) + delta;
  if (value < 0) return {};
  std::string text = std::to_string(value);
  if (text.size() < frame.size()) {
    text.insert(0, frame.size() - text.size(), '0');
  }
  return text;
}

std::string OtherCamera(const std::string& camera) {
  return camera == "left" ? "right" : "left";
}

// The frames shipped as PNG in one camera folder ("0006.png" -> "0006").
// Other files (the WebP release's .webp, stray files) are not frames of this
// reader.
std::set<std::string> ListFrames(const fs::path& dir) {
  std::set<std::string> frames;
  if (!IsDirectory(dir)) return frames;
  for (const fs::path& path : ListDirectory(dir)) {
    const std::string name = path.filename().string();
    if (name.size() > 4 && name.compare(name.size() - 4, 4, ".png") == 0 &&
        IsDigits(std::string_view(name).substr(0, name.size() - 4))) {
      frames.insert(name.substr(0, name.size() - 4));
    }
  }
  return frames;
}

// ---------------------------------------------------------------------------
// The authors' exclusion list (lmb-freiburg/flownet2#154): one image per
// line, relative to frames_<pass>pass/, e.g. "TRAIN/A/0004/left/0006.png".

struct ExclusionList {
  bool used = false;
  std::string sha256;
  std::set<std::string> images;  // "TRAIN/A/0004/left/0006"
};

ExclusionList ReadExclusionList(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  const std::string text(bytes.begin(), bytes.end());
  ExclusionList list;
  list.used = true;
  list.sha256 = Sha256Hex(text);
  size_t begin = 0;
  int line_number = 0;
  while (begin < text.size()) {
    size_t end = text.find('\n', begin);
    if (end == std::string::npos) end = text.size();
    std::string line = text.substr(begin, end - begin);
    begin = end + 1;
    ++line_number;
    while (!line.empty() &&
           (line.back() == '\r' || line.back() == ' ' || line.back() == '\t')) {
      line.pop_back();
    }
    size_t first = 0;
    while (first < line.size() && (line[first] == ' ' || line[first] == '\t')) {
      ++first;
    }
    line.erase(0, first);
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> parts;
    size_t part_begin = 0;
    while (true) {
      const size_t slash = line.find('/', part_begin);
      parts.push_back(line.substr(part_begin, slash - part_begin));
      if (slash == std::string::npos) break;
      part_begin = slash + 1;
    }
    const bool ok =
        parts.size() == 5 && (parts[0] == "TRAIN" || parts[0] == "TEST") &&
        !parts[1].empty() && IsDigits(parts[2]) &&
        (parts[3] == "left" || parts[3] == "right") && parts[4].size() > 4 &&
        parts[4].compare(parts[4].size() - 4, 4, ".png") == 0 &&
        IsDigits(std::string_view(parts[4]).substr(0, parts[4].size() - 4));
    if (!ok) {
      throw FileError(path,
                      "line " + std::to_string(line_number) + " '" + line +
                          "' is not an image path of the form "
                          "TRAIN/A/0004/left/0006.png");
    }
    list.images.insert(line.substr(0, line.size() - 4));
  }
  return list;
}

// ---------------------------------------------------------------------------
// Enumeration.

std::vector<SceneDir> ListScenes(const SceneFlowLayout& layout,
                                 const fs::path& frames_root,
                                 const std::string& split) {
  std::vector<SceneDir> scenes;
  auto is_dir = [&](const fs::path& path) { return IsDirectory(path); };
  if (layout.nesting == SceneNesting::kSceneName) {
    for (const fs::path& scene : ListDirectory(frames_root)) {
      if (!is_dir(scene)) continue;
      const std::string name = scene.filename().string();
      scenes.push_back({name, "train", name});
    }
    return scenes;
  }
  for (const std::string folder : {"TEST", "TRAIN"}) {
    const std::string split_name = ToLower(folder);
    if (!split.empty() && split != split_name) continue;
    const fs::path split_dir = frames_root / folder;
    if (!is_dir(split_dir)) continue;
    for (const fs::path& letter : ListDirectory(split_dir)) {
      if (!is_dir(letter)) continue;
      for (const fs::path& sequence : ListDirectory(letter)) {
        if (!is_dir(sequence)) continue;
        const std::string letter_name = letter.filename().string();
        const std::string sequence_name = sequence.filename().string();
        scenes.push_back(
            {folder + "/" + letter_name + "/" + sequence_name,
             split_name,
             split_name + "_" + letter_name + "_" + sequence_name});
      }
    }
  }
  // Sorted by relative path (byte order), like every listing.
  std::sort(
      scenes.begin(), scenes.end(), [](const SceneDir& a, const SceneDir& b) {
        return a.relative < b.relative;
      });
  return scenes;
}

struct EnumerationCounts {
  uint64_t excluded = 0;              // samples dropped by the exclusion list
  uint64_t flows_without_target = 0;  // edge flows (0015 forward, ...)
};

class SceneFlowSource : public EntrySampleSource<SceneFlowEntry> {
 public:
  SceneFlowSource(std::vector<SceneFlowEntry> entries,
                  nlohmann::json byte_options,
                  fs::path root)
      : EntrySampleSource(std::move(entries), std::move(byte_options)),
        root_(std::move(root)) {}

 protected:
  Sample ConvertEntry(const SceneFlowEntry& entry) const override;

 private:
  fs::path root_;
};

SampleImage ReadPngImage(const fs::path& path) {
  SampleImage image = ReadSampleImage(path);
  if (image.reencoded || image.ext != "png") {
    throw FileError(path,
                    "is not a PNG (the SceneFlow reader reads the PNG release "
                    "of frames_*pass; the WebP release is not read)");
  }
  return image;
}

// Marks invalid every pixel whose occlusion map value is nonzero.
void ApplyOcclusionMap(const fs::path& path, FlowField& field) {
  const cv::Mat occlusion = ReadImage(path, cv::IMREAD_UNCHANGED);
  if (occlusion.channels() != 1 || occlusion.depth() != CV_8U) {
    throw FileError(path,
                    "occlusion map must be a 1-channel 1- or 8-bit PNG, got " +
                        std::to_string(occlusion.channels()) + " channel(s)");
  }
  if (occlusion.size() != field.flow.size()) {
    throw FileError(path,
                    "occlusion map is " + std::to_string(occlusion.cols) + "x" +
                        std::to_string(occlusion.rows) +
                        " but the disparity is " +
                        std::to_string(field.flow.cols) + "x" +
                        std::to_string(field.flow.rows));
  }
  for (int y = 0; y < occlusion.rows; ++y) {
    const uint8_t* occluded = occlusion.ptr<uint8_t>(y);
    uint8_t* valid = field.valid.ptr<uint8_t>(y);
    for (int x = 0; x < occlusion.cols; ++x) {
      if (occluded[x] != 0) valid[x] = kInvalid;
    }
  }
}

PinholeCamera SceneFlowCamera() {
  PinholeCamera camera;
  camera.width = kSceneFlowWidth;
  camera.height = kSceneFlowHeight;
  camera.fx = camera.fy = kSceneFlowFocalPx;
  camera.cx = kSceneFlowCx;
  camera.cy = kSceneFlowCy;
  return camera;
}

// Planar depth (CV_32F, scene units) Z = f B / d from a disparity PFM; 0
// (no depth) where d is not finite or <= 0. The posed pairs rely on the
// fixed intrinsics, so the map must have the native size.
cv::Mat ReadDepthFromDisparity(const fs::path& path) {
  const PfmImage pfm = ReadPfm(path);
  if (pfm.data.channels() != 1) {
    throw FileError(path,
                    "disparity PFM holds " +
                        std::to_string(pfm.data.channels()) +
                        " channels; expected a 1-channel 'Pf' file");
  }
  if (pfm.data.size() != cv::Size(kSceneFlowWidth, kSceneFlowHeight)) {
    throw FileError(path,
                    "disparity is " + std::to_string(pfm.data.cols) + "x" +
                        std::to_string(pfm.data.rows) +
                        "; posed pairs use the fixed intrinsics of the "
                        "960x540 renders");
  }
  cv::Mat depth(pfm.data.size(), CV_32FC1);
  const double focal_baseline = kSceneFlowFocalPx * kSceneFlowBaseline;
  for (int y = 0; y < depth.rows; ++y) {
    const float* d = pfm.data.ptr<float>(y);
    float* z = depth.ptr<float>(y);
    for (int x = 0; x < depth.cols; ++x) {
      z[x] = std::isfinite(d[x]) && d[x] > 0.0f
                 ? static_cast<float>(focal_baseline / d[x])
                 : 0.0f;
    }
  }
  return depth;
}

Sample SceneFlowSource::ConvertEntry(const SceneFlowEntry& entry) const {
  const SampleImage image0 = ReadPngImage(entry.image0);
  const SampleImage image1 = ReadPngImage(entry.image1);
  FlowField field;
  const StereoReference reference =
      entry.camera == "left" ? StereoReference::kLeft : StereoReference::kRight;
  if (entry.kind == SampleKind::kPosed) {
    const cv::Mat depth0 = ReadDepthFromDisparity(entry.ground_truth);
    const cv::Mat depth1 = ReadDepthFromDisparity(entry.ground_truth1);
    DepthToFlowOptions flow_options;
    flow_options.occlusion_threshold = kPosedOcclusionThreshold;
    const PinholeCamera camera = SceneFlowCamera();
    field = DepthPoseToFlow(camera,
                            depth0,
                            camera,
                            entry.cam1_from_cam0,
                            DepthKind::kPlanarZ,
                            depth1,
                            flow_options)
                .flow;
  } else if (entry.kind == SampleKind::kTemporalFlow) {
    // "PF" with a dummy third channel; ReadPfmFlow reads channels 0, 1 in
    // one pass and rejects a 1-channel file.
    field = ReadPfmFlow(entry.ground_truth);
  } else {
    const PfmImage pfm = ReadPfm(entry.ground_truth);
    if (pfm.data.channels() != 1) {
      throw FileError(entry.ground_truth,
                      "disparity PFM holds " +
                          std::to_string(pfm.data.channels()) +
                          " channels; expected a 1-channel 'Pf' file");
    }
    // The full release stores positive disparity for both views; the
    // DispNet/FlowNet2.0 subset stores negative values. A map with negative
    // values and no positive one is the subset: say so instead of emitting
    // an all-invalid sample.
    int positive = 0;
    int negative = 0;
    for (int y = 0; y < pfm.data.rows; ++y) {
      const float* row = pfm.data.ptr<float>(y);
      for (int x = 0; x < pfm.data.cols; ++x) {
        if (row[x] > 0.0f) ++positive;
        if (row[x] < 0.0f) ++negative;
      }
    }
    if (positive == 0 && negative > 0) {
      throw FileError(entry.ground_truth,
                      "disparity is negative everywhere: this looks like the "
                      "FlyingThings3D subset (DispNet/FlowNet2.0), which "
                      "stores negative disparity; this reader reads the full "
                      "release (positive disparity for both views)");
    }
    field = DisparityToFlow(pfm.data, reference);
    if (!entry.occlusion.empty()) ApplyOcclusionMap(entry.occlusion, field);
  }
  const std::string what = entry.planned.key;
  CheckSameSize(image0.size, field.flow.size(), what + " (img0)");
  CheckSameSize(image1.size, field.flow.size(), what + " (img1)");
  FinalizeFlowField(field);

  Sample sample;
  sample.key = entry.planned.key;
  sample.image0 = image0.bytes;
  sample.image1 = image1.bytes;
  sample.image0_ext = image0.ext;
  sample.image1_ext = image1.ext;
  sample.flow = std::move(field);
  const bool stereo = entry.kind == SampleKind::kStereo;
  const bool posed = entry.kind == SampleKind::kPosed;
  nlohmann::json meta = BaseSampleMeta(
      entry.planned,
      entry.split,
      entry.reverse_key,
      image0.size,
      image1.size,
      stereo ? kStereoValidRule : (posed ? kPosedValidRule : kFlowValidRule));
  meta["pass"] = entry.pass;
  meta["scene"] = entry.scene;
  meta["camera"] = entry.camera;
  meta["frame0"] = entry.frame0;
  meta["frame1"] = entry.frame1;
  meta["camera_model"] = "pinhole";
  const bool native_size =
      image0.size == cv::Size(kSceneFlowWidth, kSceneFlowHeight);
  if (native_size) {
    const nlohmann::json K = CameraMatrixJson(
        kSceneFlowFocalPx, kSceneFlowFocalPx, kSceneFlowCx, kSceneFlowCy);
    meta["K0"] = K;
    meta["K1"] = K;
    // Hard-coded by public loaders; the dataset page's matrix was not
    // retrievable (docs/datasets/flyingthings3d.md).
    meta["intrinsics_confirmed"] = false;
  }
  if (stereo) {
    meta["reference"] = entry.camera;
    meta["disparity_source"] = "disparity";
    meta["baseline"] = kSceneFlowBaseline;
    meta["baseline_unit"] = "scene unit (unconfirmed)";
    if (native_size) meta["focal_px"] = kSceneFlowFocalPx;
    if (!entry.occlusion.empty()) {
      meta["occlusion_source"] = RelativeToRoot(root_, entry.occlusion);
    }
  } else if (posed) {
    meta["T_10"] = PoseMatrixJson(entry.cam1_from_cam0);
    meta["depth_unit"] = "scene unit";
    meta["pose_unit"] = "scene unit";
    meta["depth_kind"] = "planar_z";
    meta["depth_source"] = "disparity (Z = 1050 px x 1 unit / d)";
    meta["pose_convention"] =
        "camera_data.txt camera-to-world, Blender camera axes (x right, y up, "
        "z backward)";
    // Established from the geometry of a shipped camera_data.txt (Driving)
    // and the RAFT-3D loader, not from the dataset page.
    meta["pose_convention_confirmed"] = false;
    meta["covisibility"] = entry.covisibility;
    meta["occlusion_threshold"] = kPosedOcclusionThreshold;
  } else {
    meta["direction"] = entry.direction;
  }
  sample.meta = std::move(meta);
  return sample;
}

std::string TaskListName(const std::set<TaskKind>& tasks) {
  std::string names;
  for (TaskKind task : tasks) {
    if (!names.empty()) names += ",";
    names += TaskKindName(task);
  }
  return names;
}

std::unique_ptr<SampleSource> OpenSceneFlow(const SceneFlowLayout& layout,
                                            const DatasetReader& reader,
                                            const ReaderOptions& options) {
  const std::string dataset(layout.dataset);
  CheckDatasetRoot(options.root, dataset);
  // The folder names are upper case (TRAIN/TEST); both spellings select.
  const std::string split = ToLower(options.split);
  CheckChoice(dataset, "split", split, reader.splits);
  CheckChoice(dataset, "pass", options.pass, reader.passes);
  CheckChoice(dataset, "camera", options.camera, reader.cameras);
  const std::string pass = options.pass.empty() ? "clean" : options.pass;
  std::vector<std::string> cameras;
  for (std::string_view camera : reader.cameras) {
    if (options.camera.empty() || options.camera == camera) {
      cameras.emplace_back(camera);
    }
  }
  const std::set<TaskKind> tasks = options.tasks.empty()
                                       ? std::set<TaskKind>{TaskKind::kFlow,
                                                            TaskKind::kStereo,
                                                            TaskKind::kPosed}
                                       : options.tasks;

  const fs::path& root = options.root;
  const std::string frames_folder = "frames_" + pass + "pass";
  const fs::path frames_root = root / frames_folder;
  if (!IsDirectory(frames_root)) {
    std::string reason = "holds no " + frames_folder + " folder (" + dataset +
                         " layout: " + frames_folder +
                         (layout.nesting == SceneNesting::kSceneName
                              ? "/<scene>/left/0000.png)"
                              : "/TRAIN/A/0000/left/0006.png)");
    if (IsDirectory(root / (frames_folder + "_webp"))) {
      reason += "; only the WebP release " + frames_folder +
                "_webp is present, and this reader reads the PNG release";
    }
    throw FileError(root, reason);
  }

  ExclusionList exclusions;
  if (!layout.has_exclusion_list) {
    if (!options.exclusion_file.empty()) {
      throw std::invalid_argument(dataset +
                                  " has no exclusion list (--exclusion-file "
                                  "applies to flyingthings3d)");
    }
  } else if (!options.exclusion_file.empty()) {
    if (!IsRegularFile(options.exclusion_file)) {
      throw FileError(options.exclusion_file,
                      "exclusion list does not exist or is not a file");
    }
    exclusions = ReadExclusionList(options.exclusion_file);
  } else if (IsRegularFile(root / kExclusionListName)) {
    exclusions = ReadExclusionList(root / kExclusionListName);
  }

  std::vector<SceneFlowEntry> entries;
  EnumerationCounts counts;
  const std::vector<SceneDir> scenes = ListScenes(layout, frames_root, split);
  for (const SceneDir& scene : scenes) {
    std::map<std::string, std::set<std::string>> frames;
    for (const std::string camera : {"left", "right"}) {
      frames[camera] = ListFrames(frames_root / scene.relative / camera);
    }
    auto image_path = [&](const std::string& camera, const std::string& f) {
      return frames_root / scene.relative / camera / (f + ".png");
    };
    auto excluded = [&](const std::string& camera, const std::string& frame) {
      return exclusions.images.count(scene.relative + "/" + camera + "/" +
                                     frame) > 0;
    };
    auto add = [&](SceneFlowEntry entry, const std::string& key_text) {
      entry.planned.key = MakeSampleKey(key_text);
      entry.planned.dataset = dataset;
      entry.planned.group = scene.split;
      entry.planned.source_paths = {RelativeToRoot(root, entry.image0),
                                    RelativeToRoot(root, entry.image1),
                                    RelativeToRoot(root, entry.ground_truth)};
      if (!entry.occlusion.empty()) {
        entry.planned.source_paths.push_back(
            RelativeToRoot(root, entry.occlusion));
      }
      if (entry.kind == SampleKind::kPosed) {
        entry.planned.source_paths.push_back(
            RelativeToRoot(root, entry.ground_truth1));
        entry.planned.source_paths.push_back(
            RelativeToRoot(root, entry.camera_data));
      }
      // PNG bytes as shipped + float32 flow (8 bytes/px) and its mask; the
      // ground truth file holds 4 (disparity) or 12 (flow) bytes/px.
      const uint64_t gt_bytes = FileSizeOrZero(entry.ground_truth);
      entry.planned.estimated_bytes =
          FileSizeOrZero(entry.image0) + FileSizeOrZero(entry.image1) +
          (entry.kind == SampleKind::kTemporalFlow ? 2 * gt_bytes / 3
                                                   : 2 * gt_bytes);
      entry.split = scene.split;
      entry.pass = pass;
      entry.scene = scene.relative;
      entries.push_back(std::move(entry));
    };
    const std::string key_prefix =
        dataset + "_" + scene.key_parts + "_" + pass + "_";

    if (tasks.count(TaskKind::kStereo) > 0) {
      for (const std::string& frame : frames["left"]) {
        if (frames["right"].count(frame) == 0) continue;
        for (const std::string& camera : cameras) {
          const fs::path disparity =
              root / "disparity" / scene.relative / camera / (frame + ".pfm");
          if (!IsRegularFile(disparity)) continue;
          if (excluded(camera, frame)) {
            ++counts.excluded;
            continue;
          }
          SceneFlowEntry entry;
          entry.planned.task = TaskKind::kStereo;
          entry.kind = SampleKind::kStereo;
          entry.camera = camera;
          entry.frame0 = frame;
          entry.frame1 = frame;
          entry.image0 = image_path(camera, frame);
          entry.image1 = image_path(OtherCamera(camera), frame);
          entry.ground_truth = disparity;
          const fs::path occlusion = root / std::string(kOcclusionFolder) /
                                     scene.relative / camera / (frame + ".png");
          if (IsRegularFile(occlusion)) entry.occlusion = occlusion;
          add(std::move(entry),
              key_prefix + frame + (camera == "left" ? "_l2r" : "_r2l"));
        }
      }
    }

    // Posed pairs of each camera: depth from the disparity of both frames +
    // camera_data.txt, chosen by covisibility (core/pair_selection.h
    // defaults, DESIGN.md §5). Frames missing from camera_data.txt (some
    // FlyingThings3D sequences) and excluded images take no part.
    const fs::path camera_data = root / std::string(kCameraDataFolder) /
                                 scene.relative / std::string(kCameraDataName);
    if (tasks.count(TaskKind::kPosed) > 0 && IsRegularFile(camera_data)) {
      std::map<int, SceneFlowCameraFrame> poses;
      PlannedSample base;
      base.dataset = dataset;
      base.task = TaskKind::kPosed;
      base.group = scene.split;
      try {
        for (const SceneFlowCameraFrame& f :
             ReadSceneFlowCameraData(camera_data))
          poses.emplace(f.frame, f);
      } catch (const FileError& e) {
        // No pose, no posed pair of this scene: one reject stands for them.
        PlannedSample planned = base;
        planned.key = MakeSampleKey(key_prefix + "posed_unreadable");
        planned.source_paths = {RelativeToRoot(root, camera_data)};
        AppendPlanningRejects(
            entries,
            {PlanningReject(std::move(planned),
                            e,
                            "every posed pair of " + scene.relative +
                                " is dropped: its pairs cannot be known "
                                "without the poses, so this one reject "
                                "stands for them")});
      }
      for (const std::string& camera : cameras) {
        std::vector<std::string> views;
        std::vector<Rigid3d> cam_from_world;
        for (const std::string& frame : frames[camera]) {
          const auto pose = poses.find(std::stoi(frame));
          if (pose == poses.end() ||
              !IsRegularFile(root / "disparity" / scene.relative / camera /
                             (frame + ".pfm"))) {
            continue;
          }
          if (excluded(camera, frame)) {
            ++counts.excluded;
            continue;
          }
          views.push_back(frame);
          cam_from_world.push_back(camera == "left"
                                       ? pose->second.LeftCamFromWorld()
                                       : pose->second.RightCamFromWorld());
        }
        auto disparity_path = [&](int i) {
          return root / "disparity" / scene.relative / camera /
                 (views[i] + ".pfm");
        };
        const PinholeCamera view_camera = SceneFlowCamera();
        const PosedPairSelection selection = SelectPosedPairsOfReadableViews(
            static_cast<int>(views.size()), [&](int i) {
              return PosedView{view_camera,
                               cam_from_world[i],
                               ReadDepthFromDisparity(disparity_path(i)),
                               DepthKind::kPlanarZ};
            });
        for (const ScoredPair& pair : selection.pairs) {
          for (const bool forward : {true, false}) {
            const int i0 = forward ? pair.frame0 : pair.frame1;
            const int i1 = forward ? pair.frame1 : pair.frame0;
            SceneFlowEntry entry;
            entry.planned.task = TaskKind::kPosed;
            entry.kind = SampleKind::kPosed;
            entry.camera = camera;
            entry.frame0 = views[i0];
            entry.frame1 = views[i1];
            entry.image0 = image_path(camera, views[i0]);
            entry.image1 = image_path(camera, views[i1]);
            entry.ground_truth = disparity_path(i0);
            entry.ground_truth1 = disparity_path(i1);
            entry.camera_data = camera_data;
            entry.cam1_from_cam0 =
                cam_from_world[i1] * cam_from_world[i0].Inverse();
            entry.covisibility = pair.covisibility;
            add(std::move(entry),
                key_prefix + camera + "_posed_" + views[i0] + "_" + views[i1]);
          }
        }
        AppendPlanningRejects(
            entries,
            DroppedViewRejects(selection,
                               base,
                               root,
                               key_prefix + camera + "_posed_",
                               static_cast<int>(views.size()),
                               [&](int i) { return views[i]; }));
      }
    }

    if (tasks.count(TaskKind::kFlow) > 0) {
      for (const std::string& camera : cameras) {
        for (const std::string direction : {"into_future", "into_past"}) {
          const bool future = direction == "into_future";
          const fs::path flow_dir =
              root / "optical_flow" / scene.relative / direction / camera;
          if (!IsDirectory(flow_dir)) continue;
          const std::string prefix =
              future ? "OpticalFlowIntoFuture_" : "OpticalFlowIntoPast_";
          const std::string suffix = camera == "left" ? "_L.pfm" : "_R.pfm";
          for (const fs::path& path : ListDirectory(flow_dir)) {
            const std::string name = path.filename().string();
            if (name.size() <= prefix.size() + suffix.size() ||
                name.compare(0, prefix.size(), prefix) != 0 ||
                name.compare(
                    name.size() - suffix.size(), suffix.size(), suffix) != 0) {
              continue;
            }
            const std::string frame = name.substr(
                prefix.size(), name.size() - prefix.size() - suffix.size());
            if (!IsDigits(frame)) continue;
            const std::string target = NeighbourFrame(frame, future ? 1 : -1);
            // The flow of the last frame into the future (and of the first
            // into the past) points at an image that is not shipped
            // (flownet2#210): decided by the images present.
            if (frames[camera].count(frame) == 0 || target.empty() ||
                frames[camera].count(target) == 0) {
              ++counts.flows_without_target;
              continue;
            }
            if (excluded(camera, frame)) {
              ++counts.excluded;
              continue;
            }
            SceneFlowEntry entry;
            entry.planned.task = TaskKind::kFlow;
            entry.kind = SampleKind::kTemporalFlow;
            entry.camera = camera;
            entry.frame0 = frame;
            entry.frame1 = target;
            entry.direction = direction;
            entry.image0 = image_path(camera, frame);
            entry.image1 = image_path(camera, target);
            entry.ground_truth = path;
            add(std::move(entry),
                key_prefix + camera + "_" + frame + "_" + target);
          }
        }
      }
    }
  }

  // Reverse keys: l2r <-> r2l of the same frame; F -> F+1 <-> F+1 -> F.
  std::set<std::string> keys;
  for (const SceneFlowEntry& entry : entries) {
    if (!keys.insert(entry.planned.key).second) {
      throw std::invalid_argument(
          "two samples of " + dataset + " map to the key " + entry.planned.key +
          " (scene folder names that differ only in case or punctuation)");
    }
  }
  for (SceneFlowEntry& entry : entries) {
    if (entry.planned.planning_error) continue;
    std::string reverse;
    const std::string& key = entry.planned.key;
    if (entry.kind == SampleKind::kStereo) {
      reverse = key.substr(0, key.size() - 3) +
                (entry.camera == "left" ? "r2l" : "l2r");
    } else {
      const size_t cut =
          key.size() - entry.frame0.size() - entry.frame1.size() - 1;
      reverse = key.substr(0, cut) + entry.frame1 + "_" + entry.frame0;
    }
    if (keys.count(reverse) > 0) entry.reverse_key = reverse;
  }

  if (entries.empty()) {
    throw FileError(root,
                    "holds no " + dataset + " sample for --tasks " +
                        TaskListName(tasks) + ", --split '" + split +
                        "', --pass " + pass + ", --camera '" + options.camera +
                        "' (" + std::to_string(counts.excluded) +
                        " excluded by the exclusion list, " +
                        std::to_string(counts.flows_without_target) +
                        " flows without a shipped target image)");
  }
  ApplyLimit(entries, options.limit);
  const PairSelectionOptions selection;
  nlohmann::json byte_options = {
      {"dataset", dataset},
      {"posed",
       {{"window", selection.window},
        {"min_covisibility", selection.min_covisibility},
        {"max_covisibility", selection.max_covisibility},
        {"pairs_per_frame", selection.pairs_per_frame},
        {"occlusion_threshold", kPosedOcclusionThreshold}}},
      {"tasks", TaskListName(tasks)},
      {"split", split},
      {"pass", pass},
      {"camera", options.camera},
      {"max_abs_flow", "flow_bound_px = 2 max(W, H)"},
      {"max_disparity", "flow_bound_px = 2 max(W, H)"},
      {"occlusion_maps", std::string(kOcclusionFolder) + " where present"},
  };
  if (layout.has_exclusion_list) {
    byte_options["exclusion_list"] =
        exclusions.used ? nlohmann::json{{"used", true},
                                         {"entries", exclusions.images.size()},
                                         {"sha256", exclusions.sha256},
                                         {"excluded_samples", counts.excluded}}
                        : nlohmann::json{{"used", false}};
  }
  return std::make_unique<SceneFlowSource>(
      std::move(entries), std::move(byte_options), root);
}

// ---------------------------------------------------------------------------
// Synthetic generator.

// The demo scene spans ~4 units; at fx = 1050 and baseline 1 its disparities
// from the demo view would be 250-500 px (most of the left image would see
// beyond the right one). Moving the cameras back 3x gives 60-130 px, the
// range of real FlyingThings3D frames (the real sample A-0032-0006: 1.2-130).
constexpr double kSynthDistanceScale = 3.0;
// Per-frame camera motion, larger than the demo default so that flows at
// the larger distance are tens of pixels and consecutive frames overlap by
// less than the pair selection's upper covisibility bound (0.95: a step of
// 0.3 gave 0.967), so posed pairs exist between neighbouring frames.
constexpr double kSynthStep = 1.3;
constexpr double kSynthTurnDegrees = 2.0;

std::string FrameName(int frame) {
  char text[16];
  std::snprintf(text, sizeof(text), "%04d", frame);
  return text;
}

void CreateDirectories(const fs::path& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) throw FileError(dir, "cannot create folder: " + error.message());
}

// Float32 map of the geometric flow (or disparity via `sign` * u) wherever
// the point projects in front of the other camera; NaN where it does not
// (no hit, behind): the dense convention of the real data, whose NaNs mark
// undefined values (MaskFlownet#39).
cv::Mat GeometricFlow(const CorrespondenceResult& c) {
  cv::Mat flow(c.flow.size(), CV_32FC2);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int y = 0; y < flow.rows; ++y) {
    const cv::Vec2d* src = c.flow.ptr<cv::Vec2d>(y);
    const uint8_t* status = c.status.ptr<uint8_t>(y);
    cv::Vec2f* dst = flow.ptr<cv::Vec2f>(y);
    for (int x = 0; x < flow.cols; ++x) {
      const auto s = static_cast<CorrespondenceStatus>(status[x]);
      const bool defined = s == CorrespondenceStatus::kValid ||
                           s == CorrespondenceStatus::kOutOfView ||
                           s == CorrespondenceStatus::kOccluded;
      dst[x] = defined ? cv::Vec2f(static_cast<float>(src[x][0]),
                                   static_cast<float>(src[x][1]))
                       : cv::Vec2f(nan, nan);
    }
  }
  return flow;
}

cv::Mat GeometricDisparity(const StereoResult& stereo, StereoReference ref) {
  const cv::Mat flow = GeometricFlow(stereo.correspondence);
  cv::Mat disparity(flow.size(), CV_32FC1);
  for (int y = 0; y < flow.rows; ++y) {
    const cv::Vec2f* src = flow.ptr<cv::Vec2f>(y);
    float* dst = disparity.ptr<float>(y);
    for (int x = 0; x < flow.cols; ++x) {
      dst[x] = ref == StereoReference::kLeft ? -src[x][0] : src[x][0];
    }
  }
  return disparity;
}

void SynthSceneFlow(const SceneFlowLayout& layout,
                    const SynthOptions& options) {
  if (options.sequences < 1 || options.frames < 1) {
    throw std::invalid_argument("synth " + std::string(layout.dataset) +
                                ": sequences and frames must be >= 1");
  }
  const Scene scene = MakeSynthScene(options.seed);
  PinholeCamera camera;
  camera.width = kSceneFlowWidth;
  camera.height = kSceneFlowHeight;
  camera.fx = camera.fy = kSceneFlowFocalPx;
  camera.cx = kSceneFlowCx;
  camera.cy = kSceneFlowCy;
  SynthTrajectoryOptions trajectory;
  trajectory.distance_scale = kSynthDistanceScale;
  trajectory.step = kSynthStep;
  trajectory.turn_degrees = kSynthTurnDegrees;
  const fs::path& out = options.out;
  SynthFrames frames_written(options,
                             static_cast<uint64_t>(options.sequences) *
                                 static_cast<uint64_t>(options.frames));
  for (int s = 0; s < options.sequences; ++s) {
    const std::string scene_dir =
        layout.nesting == SceneNesting::kSplitLetterSequence
            ? "TRAIN/A/" + FrameName(s)
            : "synth_scene_" + std::to_string(s) + "_x2";
    // One pose before the first shipped frame and one after the last: the
    // real data ships the edge flows into the unshipped frames 0005 / 0016.
    const std::vector<Rigid3d> poses =
        SynthTrajectory(options.seed, s, options.frames + 2, trajectory);
    auto rig_at = [&](int pose_index) {
      return StereoRig{camera, poses.at(pose_index), kSceneFlowBaseline};
    };
    for (const std::string camera_name : {"left", "right"}) {
      for (const std::string pass : {"cleanpass", "finalpass"}) {
        CreateDirectories(out / ("frames_" + pass) / scene_dir / camera_name);
      }
      CreateDirectories(out / "disparity" / scene_dir / camera_name);
      for (const std::string direction : {"into_future", "into_past"}) {
        CreateDirectories(out / "optical_flow" / scene_dir / direction /
                          camera_name);
      }
    }
    // camera_data.txt: c2w with Blender camera axes for each shipped frame
    // (X_opencv = S X_blender, so world_from_blender = world_from_opencv S).
    std::vector<SceneFlowCameraFrame> camera_frames;
    const Matrix3d opencv_from_blender =
        OpenCVFromCameraAxes(CameraAxes::kOpenGL);
    auto blender_c2w = [&](const RayCastCamera& view) {
      const Rigid3d world_from_cam = view.cam_from_world().Inverse();
      Matrix4d m = Matrix4d::Identity();
      m.topLeftCorner<3, 3>() = world_from_cam.rotation * opencv_from_blender;
      m.topRightCorner<3, 1>() = world_from_cam.translation;
      return m;
    };
    for (int i = 0; i < options.frames; ++i) {
      const StereoRig rig = rig_at(i + 1);
      SceneFlowCameraFrame f;
      f.frame = layout.synth_first_frame + i;
      f.left = blender_c2w(rig.Left());
      f.right = blender_c2w(rig.Right());
      camera_frames.push_back(f);
    }
    {
      const fs::path camera_dir =
          out / std::string(kCameraDataFolder) / scene_dir;
      CreateDirectories(camera_dir);
      std::ostringstream text;
      WriteSceneFlowCameraData(text, camera_frames);
      const std::string bytes = text.str();
      WriteFileBytes(camera_dir / std::string(kCameraDataName), AsBytes(bytes));
    }
    for (int i = 0; i < options.frames; ++i) {
      const std::string frame = FrameName(layout.synth_first_frame + i);
      const StereoRig rig = rig_at(i + 1);
      for (const std::string camera_name : {"left", "right"}) {
        const bool left = camera_name == "left";
        const RayCastCamera view = left ? rig.Left() : rig.Right();
        const cv::Mat image = Render(scene, view).image;
        WritePng(out / "frames_cleanpass" / scene_dir / camera_name /
                     (frame + ".png"),
                 image);
        // The final pass adds blur and other effects to the same render;
        // a light blur stands in for them.
        cv::Mat final_image;
        cv::GaussianBlur(image, final_image, cv::Size(3, 3), 0.8);
        WritePng(out / "frames_finalpass" / scene_dir / camera_name /
                     (frame + ".png"),
                 final_image);

        const StereoReference reference =
            left ? StereoReference::kLeft : StereoReference::kRight;
        const StereoResult stereo = StereoDisparity(scene, rig, reference);
        WritePfm(out / "disparity" / scene_dir / camera_name / (frame + ".pfm"),
                 GeometricDisparity(stereo, reference));

        for (const bool future : {true, false}) {
          const StereoRig target_rig = rig_at(future ? i + 2 : i);
          const RayCastCamera target =
              left ? target_rig.Left() : target_rig.Right();
          const std::string name =
              std::string(future ? "OpticalFlowIntoFuture_"
                                 : "OpticalFlowIntoPast_") +
              frame + "_" + (left ? "L" : "R") + ".pfm";
          WritePfm(out / "optical_flow" / scene_dir /
                       (future ? "into_future" : "into_past") / camera_name /
                       name,
                   GeometricFlow(Correspondence(scene, view, target)));
        }
      }
      frames_written.Written();
    }
  }
}

}  // namespace

const DatasetReader& FlyingThings3DReader() {
  static const DatasetReader reader{
      [](const ReaderOptions& options) -> std::unique_ptr<SampleSource> {
        return OpenSceneFlow(kFlyingThings3D, FlyingThings3DReader(), options);
      },
      [](const SynthOptions& options) {
        SynthSceneFlow(kFlyingThings3D, options);
      },
      {"train", "test"},
      {"clean", "final"},
      {"left", "right"},
      "docs/datasets/flyingthings3d.md",
      {TaskKind::kFlow, TaskKind::kStereo, TaskKind::kPosed},
      /*exclusion_file=*/true};
  return reader;
}

const DatasetReader& MonkaaReader() {
  static const DatasetReader reader{
      [](const ReaderOptions& options) -> std::unique_ptr<SampleSource> {
        return OpenSceneFlow(kMonkaa, MonkaaReader(), options);
      },
      [](const SynthOptions& options) { SynthSceneFlow(kMonkaa, options); },
      {"train"},
      {"clean", "final"},
      {"left", "right"},
      "docs/datasets/monkaa.md",
      {TaskKind::kFlow, TaskKind::kStereo, TaskKind::kPosed}};
  return reader;
}

}  // namespace panconvert
