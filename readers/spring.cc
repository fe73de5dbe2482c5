#include "readers/spring.h"

#include "core/disparity.h"
#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/hdf5_dataset.h"
#include "synth/spring.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <set>
#include <string>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr std::string_view kDataset = "spring";
// cv-stuttgart/springwebsite faq.html: "The baseline distance between the
// cameras is 0.065m" (orthoparallel rig).
constexpr double kBaseline = 0.065;

constexpr std::string_view kFlowValidRule =
    "flow of GT pixel (2x, 2y) of the 2x-resolution .flo5 (the authors' "
    "[::2, ::2]) finite (NaN = no ground truth, a Blender artefact) and |u|, "
    "|v| < flow_bound_px; occluded and out-of-view pixels keep their (dense) "
    "flow";
constexpr std::string_view kStereoValidRule =
    "disparity of GT pixel (2x, 2y) of the 2x-resolution .dsp5 finite (NaN = "
    "no ground truth) and >= 0; d = 0 is sky at infinite depth and is valid "
    "zero flow (the benchmark scores sky pixels); occluded pixels stay valid";

enum class SpringKind { kForward, kBackward, kStereo };

struct SpringEntry {
  PlannedSample planned;
  SpringKind kind = SpringKind::kForward;
  SourcePath image0, image1, ground_truth;
  SourcePath intrinsics;  // empty when cam_data/intrinsics.txt is absent
  std::string scene, camera;
  int frame0 = 0, frame1 = 0;
  std::string reverse_key;
};

// "<prefix>FFFF<suffix>" -> FFFF (>= 1); -1 for any other name.
int FrameNumber(const std::string& name,
                const std::string& prefix,
                std::string_view suffix) {
  if (name.size() != prefix.size() + 4 + suffix.size()) return -1;
  if (name.compare(0, prefix.size(), prefix) != 0) return -1;
  if (name.compare(prefix.size() + 4, suffix.size(), suffix) != 0) return -1;
  int frame = 0;
  for (size_t i = prefix.size(); i < prefix.size() + 4; ++i) {
    if (!std::isdigit(static_cast<unsigned char>(name[i]))) return -1;
    frame = frame * 10 + (name[i] - '0');
  }
  return frame >= 1 ? frame : -1;
}

// Frame numbers of the files "<prefix>FFFF<suffix>" in `dir` (empty when the
// folder is absent: a part of Spring that was not downloaded).
std::set<int> FramesIn(const fs::path& dir,
                       const std::string& prefix,
                       std::string_view suffix) {
  std::set<int> frames;
  if (!IsDirectory(dir)) return frames;
  for (const fs::path& file : ListDirectory(dir)) {
    const int frame = FrameNumber(file.filename().string(), prefix, suffix);
    if (frame > 0) frames.insert(frame);
  }
  return frames;
}

std::string Frame4(int frame) {
  char text[16];
  std::snprintf(text, sizeof(text), "%04d", frame);
  return text;
}

// The image-resolution field of a 2x ground-truth array: image pixel (x, y)
// takes GT pixel (2x, 2y), as cv-stuttgart/spring_utils dataloader.py does
// with [::2, ::2]. That GT pixel's centre is image position (x - 0.25, y -
// 0.25) (integer-centre convention); see docs/datasets/spring.md.
cv::Mat Subsample2x(const cv::Mat& gt,
                    const cv::Size& image,
                    const fs::path& path) {
  if (gt.cols != 2 * image.width || gt.rows != 2 * image.height) {
    throw SampleError(path.string() + ": ground truth is " +
                      std::to_string(gt.cols) + "x" + std::to_string(gt.rows) +
                      ", expected twice the " + std::to_string(image.width) +
                      "x" + std::to_string(image.height) + " image (" +
                      std::to_string(2 * image.width) + "x" +
                      std::to_string(2 * image.height) + ")");
  }
  cv::Mat out(image, gt.type());
  const size_t bytes = gt.elemSize();
  for (int y = 0; y < image.height; ++y) {
    const uint8_t* src = gt.ptr<uint8_t>(2 * y);
    uint8_t* dst = out.ptr<uint8_t>(y);
    for (int x = 0; x < image.width; ++x) {
      std::copy_n(src + 2 * x * bytes, bytes, dst + x * bytes);
    }
  }
  return out;
}

SpringIntrinsics IntrinsicsOfFrame(const fs::path& path, int frame) {
  const std::vector<SpringIntrinsics> rows = ReadSpringIntrinsics(path);
  if (frame < 1 || static_cast<size_t>(frame) > rows.size()) {
    throw FileError(path,
                    "has " + std::to_string(rows.size()) + " rows; frame " +
                        std::to_string(frame) + " needs row " +
                        std::to_string(frame));
  }
  return rows[frame - 1];
}

class Spring final : public EntryReader<SpringEntry> {
 public:
  Spring()
      : EntryReader(ReaderSpec{
            .name = kDataset,
            .display_name = "Spring",
            .role = DatasetRole::kEvaluation,
            .tasks = {TaskKind::kFlow, TaskKind::kStereo},
            .layout = "train/<scene>/frame_{left,right}, flow_{FW,BW}_<cam> "
                      ".flo5, disp1_<cam> .dsp5 (GT at 2x, [::2, ::2]), "
                      "cam_data/intrinsics.txt",
            .docs = "docs/datasets/spring.md",
            .splits = {"train"},
            .cameras = {"left", "right"},
            .synth = &SynthSpring,
        }) {}

 protected:
  std::vector<SpringEntry> Enumerate(
      const ReaderOptions& options) const override;
  SampleParts Convert(const SpringEntry& entry) const override;
  nlohmann::json ByteOptions(const ReaderOptions& options) const override {
    nlohmann::json bytes = DefaultByteOptions(spec(), options);
    bytes["split"] = "train";
    bytes["camera"] = options.camera.empty() ? "left,right" : options.camera;
    return bytes;
  }
};

// The flow or disparity field at image resolution, `size` = img0's.
FlowField ReadGroundTruth(const SpringEntry& entry, const cv::Size& size) {
  FlowField field;
  if (entry.kind == SpringKind::kStereo) {
    const cv::Mat disparity = Subsample2x(
        ReadSpringDisparity(entry.ground_truth), size, entry.ground_truth);
    // Stored positive for both cameras; the left view's flow to the right
    // is (-d, 0), the right view's to the left (+d, 0) (dataloader.py:
    // "left-to-right disparity should be negative, which is not encoded").
    // d = 0 is sky at infinite depth: valid zero flow.
    DisparityToFlowOptions rule;
    rule.zero_is_valid = true;
    field = DisparityToFlow(disparity,
                            entry.camera == "left" ? StereoReference::kLeft
                                                   : StereoReference::kRight,
                            rule);
  } else {
    field.flow = Subsample2x(
        ReadSpringFlow(entry.ground_truth), size, entry.ground_truth);
    field.valid = cv::Mat(size, CV_8UC1, cv::Scalar(kValid));
  }
  // NaN (no ground truth) and |u|, |v| >= flow_bound_px become invalid in
  // the framework's FinalizeFlowField.
  return field;
}

// K0 / K1 of the pair's frames from cam_data/intrinsics.txt, or why none.
void AddIntrinsicsMeta(const SpringEntry& entry, nlohmann::json& meta) {
  if (entry.intrinsics.empty()) {
    meta["intrinsics"] =
        "absent: cam_data/intrinsics.txt not found, no K0/K1/focal_px";
    return;
  }
  const SpringIntrinsics k0 = IntrinsicsOfFrame(entry.intrinsics, entry.frame0);
  const SpringIntrinsics k1 = IntrinsicsOfFrame(entry.intrinsics, entry.frame1);
  // intrinsics.txt as stored (its pixel origin is not documented).
  meta["K0"] = CameraMatrixJson(k0.fx, k0.fy, k0.cx, k0.cy);
  meta["K1"] = CameraMatrixJson(k1.fx, k1.fy, k1.cx, k1.cy);
  // intrinsics.txt is the last source path.
  meta["intrinsics_source"] = entry.planned.source_paths.back();
  if (entry.kind == SpringKind::kStereo) meta["focal_px"] = k0.fx;
}

SampleParts Spring::Convert(const SpringEntry& entry) const {
  SampleParts parts;
  parts.image0 = ReadSampleImage(entry.image0);
  parts.image1 = ReadSampleImage(entry.image1);
  parts.flow = ReadGroundTruth(entry, parts.image0.size);
  const bool stereo = entry.kind == SpringKind::kStereo;
  parts.split = "train";
  parts.reverse_key = entry.reverse_key;
  parts.valid_rule = stereo ? kStereoValidRule : kFlowValidRule;
  nlohmann::json& meta = parts.meta;
  meta["role"] = "evaluation";
  meta["scene"] = entry.scene;
  meta["camera"] = entry.camera;
  meta["frame0"] = entry.frame0;
  meta["frame1"] = entry.frame1;
  meta["camera_model"] = "pinhole";
  meta["gt_resolution"] =
      "2x per axis, vectors in image pixels; image pixel (x, y) = GT pixel "
      "(2x, 2y) as in cv-stuttgart/spring_utils dataloader.py [::2, ::2] "
      "(that GT pixel is centred at image position (x - 0.25, y - 0.25))";
  AddIntrinsicsMeta(entry, meta);
  if (stereo) {
    meta["reference"] = entry.camera;
    meta["disparity_source"] = "disparity";
    meta["baseline"] = kBaseline;
    meta["baseline_unit"] = "m";
    // Orthoparallel rig: the right camera is the left one moved by the
    // baseline along +x, so X_right = X_left - (B, 0, 0).
    Rigid3d cam1_from_cam0;
    cam1_from_cam0.translation =
        Vector3d(entry.camera == "left" ? -kBaseline : kBaseline, 0, 0);
    meta["T_10"] = PoseMatrixJson(cam1_from_cam0);
    meta["pose_unit"] = "m";
  } else {
    meta["direction"] = entry.kind == SpringKind::kForward ? "FW" : "BW";
  }
  return parts;
}

// One scene folder train/<scene>/ being enumerated.
struct SpringScene {
  const ReaderOptions& options;
  fs::path dir;
  std::string name;
  fs::path intrinsics;  // empty when absent

  fs::path Image(const std::string& camera, int frame) const {
    return dir / ("frame_" + camera) /
           ("frame_" + camera + "_" + Frame4(frame) + ".png");
  }
  // A camera's frame_<camera>/ folder not downloaded: its samples are
  // skipped. A frame missing from a folder that is there is a reject.
  bool HasImages(const std::string& camera) const {
    return IsDirectory(dir / ("frame_" + camera));
  }
  // Frames FFFF of <folder>/<folder>_FFFF<suffix>.
  std::set<int> GroundTruthFrames(const std::string& folder,
                                  std::string_view suffix) const {
    return FramesIn(dir / folder, folder + "_", suffix);
  }
  fs::path GroundTruth(const std::string& folder,
                       int frame,
                       std::string_view suffix) const {
    return dir / folder / (folder + "_" + Frame4(frame) + std::string(suffix));
  }
};

SpringEntry MakeEntry(const SpringScene& scene,
                      SpringKind kind,
                      const std::string& camera,
                      const std::string& other_camera,
                      int frame0,
                      int frame1,
                      const fs::path& ground_truth) {
  SpringEntry entry;
  entry.kind = kind;
  entry.scene = scene.name;
  entry.camera = camera;
  entry.frame0 = frame0;
  entry.frame1 = frame1;
  entry.image0 = scene.Image(camera, frame0);
  entry.image1 = scene.Image(other_camera, frame1);
  entry.ground_truth = ground_truth;
  entry.intrinsics = scene.intrinsics;
  entry.planned.task =
      kind == SpringKind::kStereo ? TaskKind::kStereo : TaskKind::kFlow;
  entry.planned.source_paths = RootRelativeSourcePaths(
      scene.options.root,
      {entry.image0, entry.image1, entry.ground_truth, entry.intrinsics});
  // Two ~3.5 MB full-HD PNGs + float32 flow + mask of 1920x1080.
  entry.planned.estimated_bytes = 7000000 + 1920ull * 1080 * 9;
  return entry;
}

// FW of frame F (F -> F+1) and BW of F (F -> F-1), one per ground-truth
// file; FW of F and BW of F+1 are each other's reverse.
void AddFlowEntries(const SpringScene& scene,
                    const std::string& cam,
                    std::vector<SpringEntry>& entries) {
  if (!scene.HasImages(cam)) return;
  const std::string fw = "flow_FW_" + cam, bw = "flow_BW_" + cam;
  const std::set<int> forward = scene.GroundTruthFrames(fw, ".flo5");
  const std::set<int> backward = scene.GroundTruthFrames(bw, ".flo5");
  std::set<int> frames = forward;
  frames.insert(backward.begin(), backward.end());
  auto key = [&](int a, int b) {
    return MakeSampleKey("spring_" + scene.name + "_" + cam + "_" + Frame4(a) +
                         "_" + Frame4(b));
  };
  for (const int f : frames) {
    if (forward.count(f)) {
      entries.push_back(MakeEntry(scene,
                                  SpringKind::kForward,
                                  cam,
                                  cam,
                                  f,
                                  f + 1,
                                  scene.GroundTruth(fw, f, ".flo5")));
      entries.back().planned.key = key(f, f + 1);
      if (backward.count(f + 1)) entries.back().reverse_key = key(f + 1, f);
    }
    if (backward.count(f) && f > 1) {
      entries.push_back(MakeEntry(scene,
                                  SpringKind::kBackward,
                                  cam,
                                  cam,
                                  f,
                                  f - 1,
                                  scene.GroundTruth(bw, f, ".flo5")));
      entries.back().planned.key = key(f, f - 1);
      if (forward.count(f - 1)) entries.back().reverse_key = key(f - 1, f);
    }
  }
}

// The stereo pair of frame F seen from `cam`, one per disp1_<cam> file.
void AddStereoEntries(const SpringScene& scene,
                      const std::string& cam,
                      std::vector<SpringEntry>& entries) {
  const std::string other = cam == "left" ? "right" : "left";
  if (!scene.HasImages(cam) || !scene.HasImages(other)) return;
  const std::string disp = "disp1_" + cam;
  const std::set<int> other_disparities =
      scene.GroundTruthFrames("disp1_" + other, ".dsp5");
  const std::string stem = "spring_" + scene.name + "_";
  const std::string suffix = cam == "left" ? "_l2r" : "_r2l";
  const std::string other_suffix = cam == "left" ? "_r2l" : "_l2r";
  for (const int f : scene.GroundTruthFrames(disp, ".dsp5")) {
    entries.push_back(MakeEntry(scene,
                                SpringKind::kStereo,
                                cam,
                                other,
                                f,
                                f,
                                scene.GroundTruth(disp, f, ".dsp5")));
    entries.back().planned.key = MakeSampleKey(stem + Frame4(f) + suffix);
    if (other_disparities.count(f)) {
      entries.back().reverse_key =
          MakeSampleKey(stem + Frame4(f) + other_suffix);
    }
  }
}

// The folder of the training scenes: train/ under the root, or under its
// spring/ where only that exists, as when the downloaded zips hold their
// members below a top spring/ folder (docs/datasets/spring.md).
fs::path TrainFolder(const fs::path& root) {
  const fs::path nested = root / "spring" / "train";
  if (!IsDirectory(root / "train") && IsDirectory(nested)) return nested;
  return root / "train";
}

std::vector<SpringEntry> Spring::Enumerate(const ReaderOptions& options) const {
  const fs::path train = TrainFolder(options.root);
  if (!IsDirectory(train)) {
    throw FileError(options.root,
                    "holds no train/ or spring/train/ folder (Spring layout: "
                    "train/<scene>/frame_left/frame_left_0001.png, "
                    "flow_FW_left/flow_FW_left_0001.flo5, "
                    "disp1_left/disp1_left_0001.dsp5; the test split ships "
                    "no ground truth)");
  }
  std::vector<std::string> cameras = {"left", "right"};
  if (!options.camera.empty()) cameras = {options.camera};
  std::vector<SpringEntry> entries;
  for (const fs::path& scene_dir : ListDirectory(train)) {
    if (!IsDirectory(scene_dir)) continue;
    SpringScene scene{options, scene_dir, scene_dir.filename().string(), {}};
    const fs::path intrinsics = scene_dir / "cam_data" / "intrinsics.txt";
    if (IsRegularFile(intrinsics)) scene.intrinsics = intrinsics;
    for (const std::string& cam : cameras) {
      if (options.WantsTask(TaskKind::kFlow)) {
        AddFlowEntries(scene, cam, entries);
      }
      if (options.WantsTask(TaskKind::kStereo)) {
        AddStereoEntries(scene, cam, entries);
      }
    }
  }
  if (entries.empty()) {
    throw FileError(train,
                    "holds no Spring ground truth for the selected tasks and "
                    "cameras (train/<scene>/flow_{FW,BW}_<camera>/*.flo5 or "
                    "disp1_<camera>/*.dsp5 beside frame_<camera>/*.png)");
  }
  return entries;
}

}  // namespace

const Reader& SpringReader() {
  static const Spring reader;
  return reader;
}

}  // namespace panconvert
