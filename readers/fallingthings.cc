#include "readers/fallingthings.h"

#include "core/disparity.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/png16.h"
#include "synth/fallingthings.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr std::string_view kDataset = "fallingthings";
constexpr std::string_view kSettingsName = "_camera_settings.json";
constexpr std::string_view kLeftImageSuffix = ".left.jpg";
// The four files of a frame, by the suffix after its number.
constexpr std::string_view kFrameSuffixes[] = {
    kLeftImageSuffix, ".right.jpg", ".left.depth.png", ".right.depth.png"};
// Baseline of the FAT stereo pair (readme; RAFT-Stereo's loader) and the
// depth unit of the uint16 PNGs.
constexpr double kBaselineM = 0.06;
constexpr double kDepthUnitM = 1e-4;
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

// The folder holding mixed/ and single/: root itself, else root/fat.
fs::path FindFallingThingsFolder(const fs::path& root) {
  if (HoldsSplits(root)) return root;
  if (HoldsSplits(root / "fat")) return root / "fat";
  throw FileError(root,
                  "holds neither mixed/ nor single/ (nor fat/ with them): not "
                  "a Falling Things root");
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
  TextFile in = OpenTextFile(path);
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
  const double scale = fx * kBaselineM / kDepthUnitM;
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

// The frame numbers of a sequence folder, each once, sorted. A frame is
// listed when any of its four files is present, so that a frame whose left
// image is missing is rejected naming it instead of vanishing from the count.
std::vector<std::string> FrameNumbers(const fs::path& folder) {
  std::vector<std::string> frames;
  for (const fs::path& file : ListDirectory(folder)) {
    const std::string name = file.filename().string();
    for (std::string_view suffix : kFrameSuffixes) {
      if (!EndsWith(name, suffix)) continue;
      frames.push_back(name.substr(0, name.size() - suffix.size()));
      break;
    }
  }
  // In the order of the left images' names, as the frames were listed by.
  std::sort(frames.begin(),
            frames.end(),
            [](const std::string& a, const std::string& b) {
              return a + std::string(kLeftImageSuffix) <
                     b + std::string(kLeftImageSuffix);
            });
  frames.erase(std::unique(frames.begin(), frames.end()), frames.end());
  return frames;
}

// The entry of one frame's `reference` view (img0), keyed by the caller.
FatEntry MakeEntry(const ReaderOptions& options,
                   const std::string& split,
                   const fs::path& folder,
                   const std::string& frame,
                   StereoReference reference) {
  const bool left = reference == StereoReference::kLeft;
  const fs::path own = folder / (frame + (left ? ".left" : ".right"));
  const fs::path other = folder / (frame + (left ? ".right" : ".left"));
  FatEntry entry;
  entry.reference = reference;
  entry.split = split;
  entry.settings = folder / kSettingsName;
  entry.image0 = fs::path(own.string() + ".jpg");
  entry.image1 = fs::path(other.string() + ".jpg");
  entry.depth = fs::path(own.string() + ".depth.png");
  entry.planned.task = TaskKind::kStereo;
  entry.planned.source_paths = RootRelativeSourcePaths(
      options.root, {entry.image0, entry.image1, entry.depth, entry.settings});
  entry.planned.group = split;
  // Two 960x540 JPEGs (~0.1 MB each) + float32 flow + mask.
  entry.planned.estimated_bytes = 200000 + 960ull * 540 * 8 + 20000;
  return entry;
}

class FallingThings final : public EntryReader<FatEntry> {
 public:
  FallingThings()
      : EntryReader(ReaderSpec{
            .name = kDataset,
            .display_name = "FallingThings",
            .role = DatasetRole::kTraining,
            .tasks = {TaskKind::kStereo},
            .layout = "<scene>/NNNNNN.left.jpg, .right.jpg, .left.depth.png, "
                      "_camera_settings.json",
            .docs = "docs/datasets/fallingthings.md",
            .splits = {"mixed", "single"},
            .cameras = {"left", "right"},
            .synth = &SynthFallingThings,
        }) {}

 protected:
  std::vector<FatEntry> Enumerate(const ReaderOptions& options) const override;
  SampleParts Convert(const FatEntry& entry) const override;
};

// Throws FileError unless each camera's captured_image_size (when given) is
// the depth map's size.
void CheckCapturedSize(const FatEntry& entry,
                       const FatIntrinsics& camera,
                       const cv::Size& depth_size) {
  if (camera.width != 0 &&
      cv::Size(camera.width, camera.height) != depth_size) {
    throw FileError(entry.settings,
                    "captured_image_size " + std::to_string(camera.width) +
                        "x" + std::to_string(camera.height) + " differs from " +
                        entry.depth.path().filename().string());
  }
}

SampleParts FallingThings::Convert(const FatEntry& entry) const {
  const bool left = entry.reference == StereoReference::kLeft;
  const FatIntrinsics camera0 = ReadCameraSettings(entry.settings, left);
  const FatIntrinsics camera1 = ReadCameraSettings(entry.settings, !left);
  const Bytes depth_bytes = ReadFileBytes(entry.depth);
  const cv::Mat raw = DecodePng16(depth_bytes, entry.depth, 1, "FAT depth");
  SampleParts parts;
  parts.image0 = ReadSampleImage(entry.image0);
  parts.image1 = ReadSampleImage(entry.image1);
  CheckSameSize(parts.image0.size, raw.size(), entry.planned.key + " img0");
  CheckSameSize(parts.image1.size, raw.size(), entry.planned.key + " img1");
  CheckCapturedSize(entry, camera0, raw.size());
  CheckCapturedSize(entry, camera1, raw.size());
  parts.flow =
      DisparityToFlow(DisparityFromDepth(raw, camera0.fx), entry.reference);
  parts.flow_final = true;
  parts.split = entry.split;
  parts.reverse_key = entry.reverse_key;
  parts.valid_rule = kValidRule;
  nlohmann::json& meta = parts.meta;
  meta["camera"] = left ? "left" : "right";
  meta["reference"] = left ? "left" : "right";
  meta["disparity_source"] = "depth";
  meta["depth_unit"] = "1e-4 m";
  meta["depth_kind"] = "planar z (assumed, as the loaders do)";
  meta["baseline"] = kBaselineM;
  meta["focal_px"] = camera0.fx;
  meta["camera_model"] = "pinhole";
  // NDDS writes cx = W / 2, cy = H / 2: the centre of the image rectangle in
  // pixel-edge coordinates, i.e. (W - 1) / 2 in the integer-centre
  // convention of DESIGN.md §2 (docs/datasets/fallingthings.md).
  meta["K0"] = CameraMatrixJson(
      camera0.fx, camera0.fy, camera0.cx - 0.5, camera0.cy - 0.5);
  meta["K1"] = CameraMatrixJson(
      camera1.fx, camera1.fy, camera1.cx - 0.5, camera1.cy - 0.5);
  return parts;
}

std::vector<FatEntry> FallingThings::Enumerate(
    const ReaderOptions& options) const {
  const fs::path fat = FindFallingThingsFolder(options.root);
  std::vector<FatEntry> entries;
  for (const std::string split : {"mixed", "single"}) {
    if (!options.split.empty() && options.split != split) continue;
    for (const fs::path& folder :
         SequenceFolders(fat / split, split == "single")) {
      // "mixed/kitchen_0" -> "mixed_kitchen_0"; single adds the object.
      const std::string parts = RelativeToRoot(fat, folder);
      for (const std::string& frame : FrameNumbers(folder)) {
        // Both views have ground truth (.left.depth.png, .right.depth.png).
        AppendStereoViews(entries,
                          options,
                          "fallingthings_" + parts + "_" + frame,
                          true,
                          true,
                          [&](StereoReference reference) {
                            return MakeEntry(
                                options, split, folder, frame, reference);
                          });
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
  return entries;
}

}  // namespace

const Reader& FallingThingsReader() {
  static const FallingThings reader;
  return reader;
}

}  // namespace panconvert
