#include "readers/fallingthings.h"

#include "core/disparity.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/png16.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr std::string_view kDataset = "fallingthings";
constexpr std::string_view kSettingsName = "_camera_settings.json";
constexpr std::string_view kLeftImageSuffix = ".left.jpg";
// Raw depth codes: 0 = no depth; 65535 = saturated (Z >= 6.5535 m, the true
// value is unknown), both invalid.
constexpr uint16_t kSaturatedDepth = 65535;
constexpr std::string_view kValidRule =
    "d = fx * 0.06 m / (raw * 1e-4 m) from the view's uint16 depth; invalid "
    "where raw = 0 (no depth) or 65535 (saturated) or d >= flow_bound_px";

bool EndsWith(const std::string& text, std::string_view suffix) {
  return text.size() > suffix.size() &&
         text.compare(text.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool HoldsSplits(const fs::path& folder) {
  return IsDirectory(folder / "mixed") || IsDirectory(folder / "single");
}

// One view's intrinsics as `_camera_settings.json` gives them.
struct FatIntrinsics {
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;
  int width = 0, height = 0;  // captured_image_size; 0 when absent
};

double PositiveNumber(const nlohmann::json& object,
                      const char* name,
                      const fs::path& path,
                      bool allow_zero) {
  if (!object.contains(name) || !object.at(name).is_number()) {
    throw FileError(
        path, std::string("intrinsic_settings has no number '") + name + "'");
  }
  const double value = object.at(name).get<double>();
  if (!std::isfinite(value) || value < 0.0 || (!allow_zero && value == 0.0)) {
    throw FileError(path,
                    std::string("intrinsic_settings.") + name + " is " +
                        std::to_string(value));
  }
  return value;
}

// The entry of `camera_settings` for the left (index 0 / name "Left") or the
// right (index 1 / name "Right") camera. A file with a single entry serves
// both views (the loaders read entry 0 only).
FatIntrinsics ReadCameraSettings(const fs::path& path, bool left) {
  std::ifstream in = OpenTextFile(path);
  nlohmann::json json;
  try {
    json = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw FileError(path, std::string("not valid JSON: ") + e.what());
  }
  if (!json.is_object() || !json.contains("camera_settings") ||
      !json["camera_settings"].is_array() || json["camera_settings"].empty()) {
    throw FileError(path, "has no non-empty 'camera_settings' list");
  }
  const nlohmann::json& list = json["camera_settings"];
  const std::string wanted = left ? "left" : "right";
  const nlohmann::json* entry = nullptr;
  for (const nlohmann::json& candidate : list) {
    if (candidate.is_object() && candidate.contains("name") &&
        candidate["name"].is_string()) {
      std::string name = candidate["name"].get<std::string>();
      std::transform(
          name.begin(), name.end(), name.begin(), [](unsigned char c) {
            return std::tolower(c);
          });
      if (name == wanted) entry = &candidate;
    }
  }
  if (entry == nullptr) entry = &list[list.size() == 1 || left ? 0 : 1];
  if (!entry->is_object() || !entry->contains("intrinsic_settings") ||
      !(*entry)["intrinsic_settings"].is_object()) {
    throw FileError(path, "camera entry has no 'intrinsic_settings' object");
  }
  const nlohmann::json& intrinsic = (*entry)["intrinsic_settings"];
  FatIntrinsics out;
  out.fx = PositiveNumber(intrinsic, "fx", path, false);
  out.fy = PositiveNumber(intrinsic, "fy", path, false);
  out.cx = PositiveNumber(intrinsic, "cx", path, true);
  out.cy = PositiveNumber(intrinsic, "cy", path, true);
  if (entry->contains("captured_image_size")) {
    const nlohmann::json& size = (*entry)["captured_image_size"];
    if (!size.is_object() || !size.contains("width") ||
        !size.contains("height") || !size["width"].is_number_integer() ||
        !size["height"].is_number_integer()) {
      throw FileError(path, "captured_image_size needs integer width, height");
    }
    out.width = size["width"].get<int>();
    out.height = size["height"].get<int>();
  }
  return out;
}

// Disparity d = fx B / Z in double precision from the raw depth codes.
cv::Mat DisparityFromDepth(const cv::Mat& raw, double fx) {
  cv::Mat disparity(raw.size(), CV_32FC1);
  const double scale = fx * kFallingThingsBaselineM / kFallingThingsDepthUnitM;
  for (int y = 0; y < raw.rows; ++y) {
    const uint16_t* src = raw.ptr<uint16_t>(y);
    float* dst = disparity.ptr<float>(y);
    for (int x = 0; x < raw.cols; ++x) {
      const uint16_t code = src[x];
      dst[x] = code == 0 || code == kSaturatedDepth
                   ? 0.0f  // invalid for DisparityToFlow
                   : static_cast<float>(scale / code);
    }
  }
  return disparity;
}

struct FatEntry {
  PlannedSample planned;
  SourcePath image0, image1, depth, settings;
  StereoReference reference = StereoReference::kLeft;
  std::string split;
  std::string reverse_key;
};

class FallingThingsSource : public EntrySampleSource<FatEntry> {
 public:
  using EntrySampleSource::EntrySampleSource;

 protected:
  Sample ConvertEntry(const FatEntry& entry) const override {
    const bool left = entry.reference == StereoReference::kLeft;
    const FatIntrinsics camera0 = ReadCameraSettings(entry.settings, left);
    const FatIntrinsics camera1 = ReadCameraSettings(entry.settings, !left);
    const Bytes depth_bytes = ReadFileBytes(entry.depth);
    const cv::Mat raw = DecodePng16(depth_bytes, entry.depth, 1, "FAT depth");
    SampleImage image0 = ReadSampleImage(entry.image0);
    SampleImage image1 = ReadSampleImage(entry.image1);
    CheckSameSize(image0.size, raw.size(), entry.planned.key + " img0");
    CheckSameSize(image1.size, raw.size(), entry.planned.key + " img1");
    for (const FatIntrinsics* camera : {&camera0, &camera1}) {
      if (camera->width != 0 &&
          cv::Size(camera->width, camera->height) != raw.size()) {
        throw FileError(entry.settings,
                        "captured_image_size " + std::to_string(camera->width) +
                            "x" + std::to_string(camera->height) +
                            " differs from " +
                            entry.depth.path().filename().string());
      }
    }
    FlowField field =
        DisparityToFlow(DisparityFromDepth(raw, camera0.fx), entry.reference);
    // Already final (DisparityToFlow holds FinalizeFlowField's rules).

    Sample sample = MakeSample(entry.planned,
                               entry.split,
                               entry.reverse_key,
                               std::move(image0),
                               std::move(image1),
                               std::move(field),
                               kValidRule);
    sample.meta["camera"] = left ? "left" : "right";
    sample.meta["reference"] = left ? "left" : "right";
    sample.meta["disparity_source"] = "depth";
    sample.meta["depth_unit"] = "1e-4 m";
    sample.meta["depth_kind"] = "planar z (assumed, as the loaders do)";
    sample.meta["baseline"] = kFallingThingsBaselineM;
    sample.meta["focal_px"] = camera0.fx;
    sample.meta["camera_model"] = "pinhole";
    // NDDS writes cx = W / 2, cy = H / 2: the centre of the image rectangle in
    // pixel-edge coordinates, i.e. (W - 1) / 2 in the integer-centre
    // convention of DESIGN.md §2 (docs/datasets/fallingthings.md).
    sample.meta["K0"] = CameraMatrixJson(
        camera0.fx, camera0.fy, camera0.cx - 0.5, camera0.cy - 0.5);
    sample.meta["K1"] = CameraMatrixJson(
        camera1.fx, camera1.fy, camera1.cx - 0.5, camera1.cy - 0.5);
    return sample;
  }
};

// Sequence folders of a split: mixed/<scene>_<k>/ or
// single/<object>/<scene>_<k>/, sorted.
std::vector<fs::path> SequenceFolders(const fs::path& split_dir, bool single) {
  std::vector<fs::path> folders;
  if (!IsDirectory(split_dir)) return folders;
  const auto is_dir = [&](const fs::path& parent) {
    return [parent](const std::string& name) {
      return IsDirectory(parent / name);
    };
  };
  for (const fs::path& child : ListDirectory(split_dir, is_dir(split_dir))) {
    if (!single) {
      folders.push_back(child);
      continue;
    }
    for (const fs::path& scene : ListDirectory(child, is_dir(child))) {
      folders.push_back(scene);
    }
  }
  return folders;
}

std::unique_ptr<SampleSource> OpenFallingThings(const ReaderOptions& options) {
  CheckDatasetRoot(options.root, kDataset);
  if (options.tasks.count(TaskKind::kPosed) > 0) {
    throw std::invalid_argument(
        "posed pairs for fallingthings come with pair selection (issue 7); "
        "use --tasks flow,stereo");
  }
  if (!options.WantsTask(TaskKind::kStereo)) {
    throw std::invalid_argument(
        "fallingthings ships no optical flow; only --tasks stereo selects "
        "samples");
  }
  CheckChoice(kDataset, "split", options.split, {"mixed", "single"});
  CheckChoice(kDataset, "pass", options.pass, {});
  CheckChoice(kDataset, "camera", options.camera, {"left", "right"});
  const fs::path fat = FindFallingThingsFolder(options.root);
  const bool want_left = options.camera.empty() || options.camera == "left";
  const bool want_right = options.camera.empty() || options.camera == "right";

  std::vector<FatEntry> entries;
  for (const std::string split : {"mixed", "single"}) {
    if (!options.split.empty() && options.split != split) continue;
    for (const fs::path& folder :
         SequenceFolders(fat / split, split == "single")) {
      const std::vector<fs::path> lefts =
          ListDirectory(folder, [](const std::string& name) {
            return EndsWith(name, kLeftImageSuffix);
          });
      if (lefts.empty()) continue;
      // "mixed/kitchen_0" -> "mixed_kitchen_0"; single adds the object.
      const std::string parts = RelativeToRoot(fat, folder);
      const fs::path settings = folder / kSettingsName;
      for (const fs::path& left_image : lefts) {
        const std::string name = left_image.filename().string();
        const std::string frame =
            name.substr(0, name.size() - kLeftImageSuffix.size());
        const fs::path right_image = folder / (frame + ".right.jpg");
        const fs::path left_depth = folder / (frame + ".left.depth.png");
        const fs::path right_depth = folder / (frame + ".right.depth.png");
        const std::string stem = "fallingthings_" + parts + "_" + frame;
        const std::string key_l2r = MakeSampleKey(stem + "_l2r");
        const std::string key_r2l = MakeSampleKey(stem + "_r2l");
        auto add = [&](StereoReference reference) {
          const bool left = reference == StereoReference::kLeft;
          FatEntry entry;
          entry.reference = reference;
          entry.split = split;
          entry.settings = settings;
          entry.image0 = left ? left_image : right_image;
          entry.image1 = left ? right_image : left_image;
          entry.depth = left ? left_depth : right_depth;
          entry.reverse_key = left ? key_r2l : key_l2r;
          entry.planned.key = left ? key_l2r : key_r2l;
          entry.planned.dataset = std::string(kDataset);
          entry.planned.task = TaskKind::kStereo;
          entry.planned.source_paths = {
              RelativeToRoot(options.root, entry.image0),
              RelativeToRoot(options.root, entry.image1),
              RelativeToRoot(options.root, entry.depth),
              RelativeToRoot(options.root, settings)};
          entry.planned.group = split;
          // Two 960x540 JPEGs (~0.1 MB each) + float32 flow + mask.
          entry.planned.estimated_bytes = 200000 + 960ull * 540 * 8 + 20000;
          entries.push_back(std::move(entry));
        };
        if (want_left) add(StereoReference::kLeft);
        if (want_right) add(StereoReference::kRight);
      }
    }
  }
  if (entries.empty()) {
    throw FileError(fat,
                    options.split.empty()
                        ? "holds no mixed/<scene>/NNNNNN.left.jpg or "
                          "single/<object>/<scene>/NNNNNN.left.jpg (FAT "
                          "layout)"
                        : "holds no " + options.split +
                              "/.../NNNNNN.left.jpg for --split " +
                              options.split);
  }
  ApplyLimit(entries, options.limit);
  nlohmann::json byte_options = {
      {"tasks", {"stereo"}},
      {"split", options.split.empty() ? "all" : options.split},
      {"camera", options.camera.empty() ? "all" : options.camera},
      {"limit", options.limit},
  };
  return std::make_unique<FallingThingsSource>(std::move(entries),
                                               std::move(byte_options));
}

// ---------------------------------------------------------------------------
// Synthetic FAT.

// FAT's cameras (_camera_settings.json of the real folders): 960x540, 64
// degrees of horizontal field of view, fx = fy = 480 / tan(32 deg) as float32.
constexpr int kWidth = 960;
constexpr int kHeight = 540;
constexpr double kFocal = 768.16058349609375;

std::string CameraSettingsJson() {
  // The native structure (tab-indented as NDDS writes it), left then right.
  std::string text = "{\n\t\"camera_settings\": [\n";
  for (int i = 0; i < 2; ++i) {
    char block[600];
    std::snprintf(block,
                  sizeof(block),
                  "\t\t{\n"
                  "\t\t\t\"name\": \"%s\",\n"
                  "\t\t\t\"horizontal_fov\": 64,\n"
                  "\t\t\t\"intrinsic_settings\":\n\t\t\t{\n"
                  "\t\t\t\t\"resX\": %d,\n\t\t\t\t\"resY\": %d,\n"
                  "\t\t\t\t\"fx\": %.17g,\n\t\t\t\t\"fy\": %.17g,\n"
                  "\t\t\t\t\"cx\": %d,\n\t\t\t\t\"cy\": %d,\n"
                  "\t\t\t\t\"s\": 0\n\t\t\t},\n"
                  "\t\t\t\"captured_image_size\":\n\t\t\t{\n"
                  "\t\t\t\t\"width\": %d,\n\t\t\t\t\"height\": %d\n"
                  "\t\t\t}\n\t\t}%s\n",
                  i == 0 ? "Left" : "Right",
                  kWidth,
                  kHeight,
                  kFocal,
                  kFocal,
                  kWidth / 2,
                  kHeight / 2,
                  kWidth,
                  kHeight,
                  i == 0 ? "," : "");
    text += block;
  }
  text += "\t]\n}\n";
  return text;
}

// uint16 depth in 1e-4 m: round(z / 1e-4); 0 where the ray hits nothing,
// 65535 where z >= 6.5535 m (saturated, as a 16-bit render target clamps).
cv::Mat QuantisedDepth(const cv::Mat& depth64) {
  cv::Mat raw(depth64.size(), CV_16UC1, cv::Scalar(0));
  for (int y = 0; y < depth64.rows; ++y) {
    for (int x = 0; x < depth64.cols; ++x) {
      const double z = depth64.at<double>(y, x);
      if (!std::isfinite(z) || z <= 0.0) continue;
      const double code = std::round(z / kFallingThingsDepthUnitM);
      raw.at<uint16_t>(y, x) = code >= kSaturatedDepth
                                   ? kSaturatedDepth
                                   : static_cast<uint16_t>(std::max(code, 1.0));
    }
  }
  return raw;
}

void SynthFallingThings(const SynthOptions& options) {
  if (options.out.empty()) {
    throw std::invalid_argument("synth fallingthings: --out is required");
  }
  if (options.sequences < 1 || options.frames < 1) {
    throw std::invalid_argument(
        "synth fallingthings: sequences and frames must be >= 1");
  }
  StereoRig rig;
  rig.camera.width = kWidth;
  rig.camera.height = kHeight;
  rig.camera.fx = rig.camera.fy = kFocal;
  // cx = 480, cy = 270 in the file = (W - 1) / 2, (H - 1) / 2 here.
  rig.camera.cx = (kWidth - 1) / 2.0;
  rig.camera.cy = (kHeight - 1) / 2.0;
  rig.baseline = kFallingThingsBaselineM;
  const Scene scene = MakeSynthScene(options.seed);
  // Closer than the demo view so most depths stay below the 6.55 m range.
  SynthTrajectoryOptions motion;
  motion.distance_scale = 0.75;
  const std::string settings = CameraSettingsJson();
  SynthFrames frames_written(options,
                             static_cast<uint64_t>(options.sequences) *
                                 static_cast<uint64_t>(options.frames));
  for (int s = 0; s < options.sequences; ++s) {
    // Even sequences go to mixed/, odd ones to single/<object>/.
    const fs::path folder =
        s % 2 == 0
            ? options.out / "mixed" / ("kitchen_" + std::to_string(s / 2))
            : options.out / "single" / "002_master_chef_can_16k" /
                  ("kitchen_" + std::to_string(s / 2));
    std::error_code error;
    fs::create_directories(folder, error);
    if (error) {
      throw FileError(folder, "cannot create folder: " + error.message());
    }
    WriteFileBytes(folder / kSettingsName, AsBytes(settings));
    const std::vector<Rigid3d> poses =
        SynthTrajectory(options.seed, s, options.frames, motion);
    for (int f = 0; f < options.frames; ++f) {
      rig.left_from_world = poses[static_cast<size_t>(f)];
      const RenderResult left = Render(scene, rig.Left());
      const RenderResult right = Render(scene, rig.Right());
      char frame[16];
      std::snprintf(frame, sizeof(frame), "%06d", f);
      const std::string base = (folder / frame).string();
      WriteFileBytes(base + ".left.jpg", EncodeJpeg(left.image));
      WriteFileBytes(base + ".right.jpg", EncodeJpeg(right.image));
      WriteFileBytes(base + ".left.depth.png",
                     EncodePng(QuantisedDepth(left.depth64)));
      WriteFileBytes(base + ".right.depth.png",
                     EncodePng(QuantisedDepth(right.depth64)));
      frames_written.Written();
    }
  }
}

}  // namespace

fs::path FindFallingThingsFolder(const fs::path& root) {
  if (HoldsSplits(root)) return root;
  if (HoldsSplits(root / "fat")) return root / "fat";
  throw FileError(root,
                  "holds neither mixed/ nor single/ (nor fat/ with them): not "
                  "a Falling Things root");
}

const DatasetReader& FallingThingsReader() {
  static const DatasetReader reader{&OpenFallingThings,
                                    &SynthFallingThings,
                                    {"mixed", "single"},
                                    {},
                                    {"left", "right"},
                                    "docs/datasets/fallingthings.md",
                                    {TaskKind::kStereo}};
  return reader;
}

}  // namespace panconvert
