#include "readers/vkitti2.h"

#include "core/depth_flow.h"
#include "core/disparity.h"
#include "core/pair_selection.h"
#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/png16.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <stdexcept>
#include <system_error>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr std::string_view kDataset = "vkitti2";

// Camera_1 is Camera_0 translated by 0.532725 m to the right (Naver Labs
// page, as quoted by public loaders; unimatch utils/file_io.py uses the same
// value for d = f B / depth).
constexpr double kBaseline = 0.532725;
// Native image size and intrinsics (intrinsic.txt rows of every scene:
// 725.0087 725.0087 620.5 187); the reader takes fx from intrinsic.txt.
constexpr int kWidth = 1242;
constexpr int kHeight = 375;
constexpr double kFocal = 725.0087;
constexpr double kCx = 620.5;
constexpr double kCy = 187.0;
// Depth PNG: uint16 centimetres of planar depth, 65535 = sky / far clip.
constexpr uint16_t kSkyRaw = 65535;
constexpr double kMetresPerRaw = 0.01;

constexpr const char* kVersionedPrefix = "vkitti_2.0.3_";

const char* const kScenes[] = {
    "Scene01", "Scene02", "Scene06", "Scene18", "Scene20"};
const char* const kVariations[] = {"clone",
                                   "15-deg-left",
                                   "15-deg-right",
                                   "30-deg-left",
                                   "30-deg-right",
                                   "fog",
                                   "morning",
                                   "overcast",
                                   "rain",
                                   "sunset"};

constexpr const char* kValidRuleFlow =
    "B != 0 (Virtual KITTI 2 marks pixels without flow, e.g. sky, with B = "
    "0); finite; |u|, |v| < flow_bound_px";
constexpr const char* kValidRuleStereo =
    "d = fx * 0.532725 m / (raw * 0.01 m), fx from intrinsic.txt: valid "
    "where 0 < raw < 65535 (65535 = sky / far clip at 655.35 m) and d < "
    "flow_bound_px; the target may be occluded or out of view in the other "
    "image";

constexpr const char* kValidRulePosed =
    "posed (one camera): depth PNG (cm, planar) + extrinsic.txt (w2c, OpenCV "
    "axes) + intrinsic.txt -> flow by reprojection; invalid where raw depth "
    "is 0 or 65535 (sky), the point is behind camera 1 or out of view, or "
    "the target depth disagrees by more than 1 % (occlusion). Moving "
    "vehicles are not modelled: their flow is wrong in posed samples";

// Relative depth tolerance of the posed occlusion test: rendered depth
// (DESIGN.md §2). Centimetre rounding is below 1 % beyond 0.5 m.
constexpr double kPosedOcclusionThreshold = 0.01;

enum class PairKind { kForward, kBackward, kLeftToRight, kRightToLeft, kPosed };

// intrinsic.txt of one scene/variation, parsed once when the source opens;
// a broken file is reported by every sample that needs it.
struct IntrinsicsTable {
  fs::path path;
  bool present = false;
  std::string error;  // FileError reason when present but unreadable
  std::map<std::pair<int, int>, Vkitti2Intrinsics> rows;  // (frame, camera)
};

struct Vkitti2Entry {
  PlannedSample planned;
  PairKind kind = PairKind::kForward;
  std::string scene, variation;
  int camera0 = 0, camera1 = 0;  // Camera_k of img0 / img1
  int frame0 = 0, frame1 = 0;
  SourcePath image0, image1;
  SourcePath flow;            // flow pairs
  SourcePath depth;           // stereo and posed: depth of img0's camera
  SourcePath depth1;          // posed: depth of img1's camera
  Rigid3d cam1_from_cam0;     // posed
  double covisibility = 0.0;  // posed: pair selection score
  std::string reverse_key;
  std::shared_ptr<const IntrinsicsTable> intrinsics;
};

// Where the files of one tarball kind live: <root>/vkitti_2.0.3_<kind>/ as
// the tarballs extract, or <root> itself when the user merged them (as
// unimatch's datasets/VKITTI2/SceneXX/...).
fs::path KindBase(const fs::path& root, const std::string& kind) {
  const fs::path versioned = root / (kVersionedPrefix + kind);
  return IsDirectory(versioned) ? versioned : root;
}

std::string Number(int value, int width) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%0*d", width, value);
  return buffer;
}

// Frames (parsed, with the digit count) of files "<prefix><digits><suffix>".
std::vector<std::pair<int, int>> ListFrames(const fs::path& dir,
                                            const std::string& prefix,
                                            const std::string& suffix) {
  std::vector<std::pair<int, int>> frames;
  if (!IsDirectory(dir)) return frames;
  const std::regex pattern(
      prefix + "([0-9]{1,9})" +
      std::regex_replace(suffix, std::regex("\\."), "\\."));
  for (const fs::path& path : ListDirectory(dir)) {
    std::smatch match;
    const std::string name = path.filename().string();
    if (std::regex_match(name, match, pattern)) {
      frames.emplace_back(std::stoi(match[1].str()),
                          static_cast<int>(match[1].length()));
    }
  }
  std::sort(frames.begin(), frames.end());
  return frames;
}

std::shared_ptr<const IntrinsicsTable> LoadIntrinsics(const fs::path& path) {
  auto table = std::make_shared<IntrinsicsTable>();
  table->path = path;
  table->present = IsRegularFile(path);
  if (!table->present) return table;
  try {
    for (const Vkitti2Intrinsics& row : ReadVkitti2Intrinsics(path)) {
      if (!(row.fx > 0) || !(row.fy > 0) || !std::isfinite(row.fx) ||
          !std::isfinite(row.fy) || !std::isfinite(row.cx) ||
          !std::isfinite(row.cy)) {
        throw FileError(path,
                        "frame " + std::to_string(row.frame) + " camera " +
                            std::to_string(row.camera) +
                            " has a non-positive or non-finite focal length "
                            "or centre");
      }
      if (!table->rows.emplace(std::make_pair(row.frame, row.camera), row)
               .second) {
        throw FileError(path,
                        "frame " + std::to_string(row.frame) + " camera " +
                            std::to_string(row.camera) + " is listed twice");
      }
    }
  } catch (const FileError& e) {
    table->error = e.reason();
    table->rows.clear();
  }
  return table;
}

// K of (frame, camera); nullptr when the table is absent. Throws FileError
// when the file is broken or lacks the row.
const Vkitti2Intrinsics* FindIntrinsics(const IntrinsicsTable& table,
                                        int frame,
                                        int camera) {
  if (!table.present) return nullptr;
  if (!table.error.empty()) throw FileError(table.path, table.error);
  const auto it = table.rows.find({frame, camera});
  if (it == table.rows.end()) {
    throw FileError(table.path,
                    "has no row for frame " + std::to_string(frame) +
                        " camera " + std::to_string(camera));
  }
  return &it->second;
}

// Depth in metres (CV_32F), 0 where the PNG holds 0 or the sky code.
cv::Mat ReadDepthMetres(const fs::path& path) {
  const cv::Mat raw =
      DecodePng16(ReadFileBytes(path), path, 1, "Virtual KITTI 2 depth PNG");
  cv::Mat depth(raw.size(), CV_32FC1);
  for (int y = 0; y < raw.rows; ++y) {
    const uint16_t* r = raw.ptr<uint16_t>(y);
    float* z = depth.ptr<float>(y);
    for (int x = 0; x < raw.cols; ++x) {
      z[x] = r[x] == kSkyRaw || r[x] == 0
                 ? 0.0f
                 : static_cast<float>(r[x] * kMetresPerRaw);
    }
  }
  return depth;
}

PinholeCamera IntrinsicsCamera(const Vkitti2Intrinsics& k,
                               const cv::Size& size) {
  PinholeCamera camera;
  camera.width = size.width;
  camera.height = size.height;
  camera.fx = k.fx;
  camera.fy = k.fy;
  camera.cx = k.cx;
  camera.cy = k.cy;
  return camera;
}

class Vkitti2Source : public EntrySampleSource<Vkitti2Entry> {
 public:
  Vkitti2Source(fs::path root,
                std::vector<Vkitti2Entry> entries,
                nlohmann::json byte_options)
      : EntrySampleSource(std::move(entries), std::move(byte_options)),
        root_(std::move(root)) {}

 protected:
  Sample ConvertEntry(const Vkitti2Entry& entry) const override {
    const SampleImage image0 = ReadSampleImage(entry.image0);
    const SampleImage image1 = ReadSampleImage(entry.image1);
    const IntrinsicsTable& table = *entry.intrinsics;
    const bool stereo = entry.kind == PairKind::kLeftToRight ||
                        entry.kind == PairKind::kRightToLeft;
    const bool posed = entry.kind == PairKind::kPosed;
    if ((stereo || posed) && !table.present) {
      throw FileError(table.path,
                      stereo ? "is missing: stereo needs fx from intrinsic.txt "
                               "(vkitti_2.0.3_textgt)"
                             : "is missing: posed pairs need the intrinsics "
                               "of intrinsic.txt (vkitti_2.0.3_textgt)");
    }
    const Vkitti2Intrinsics* k0 =
        FindIntrinsics(table, entry.frame0, entry.camera0);
    const Vkitti2Intrinsics* k1 =
        FindIntrinsics(table, entry.frame1, entry.camera1);
    Sample sample;
    sample.key = entry.planned.key;
    nlohmann::json extra;
    std::string rule;
    if (posed) {
      const cv::Mat depth0 = ReadDepthMetres(entry.depth);
      const cv::Mat depth1 = ReadDepthMetres(entry.depth1);
      CheckSameSize(image0.size, depth0.size(), entry.depth.string());
      CheckSameSize(image1.size, depth1.size(), entry.depth1.string());
      DepthToFlowOptions flow_options;
      flow_options.occlusion_threshold = kPosedOcclusionThreshold;
      sample.flow = DepthPoseToFlow(IntrinsicsCamera(*k0, depth0.size()),
                                    depth0,
                                    IntrinsicsCamera(*k1, depth1.size()),
                                    entry.cam1_from_cam0,
                                    DepthKind::kPlanarZ,
                                    depth1,
                                    flow_options)
                        .flow;
      rule = kValidRulePosed;
      extra["T_10"] = PoseMatrixJson(entry.cam1_from_cam0);
      extra["depth_unit"] = "cm";
      extra["pose_unit"] = "m";
      extra["depth_kind"] = "planar_z";
      extra["pose_convention"] = "extrinsic.txt world-to-camera, OpenCV axes";
      extra["pose_convention_confirmed"] = false;
      extra["covisibility"] = entry.covisibility;
      extra["occlusion_threshold"] = kPosedOcclusionThreshold;
      extra["moving_objects"] = "not modelled (vehicles move)";
    } else if (!stereo) {
      sample.flow = ReadVkitti2FlowPng(entry.flow);
      rule = kValidRuleFlow;
      extra["direction"] =
          entry.kind == PairKind::kForward ? "forward" : "backward";
    } else {
      const Bytes bytes = ReadFileBytes(entry.depth);
      const cv::Mat raw =
          DecodePng16(bytes, entry.depth, 1, "Virtual KITTI 2 depth PNG");
      cv::Mat disparity(raw.size(), CV_64FC1);
      const double focal_baseline = k0->fx * kBaseline;
      for (int y = 0; y < raw.rows; ++y) {
        const uint16_t* r = raw.ptr<uint16_t>(y);
        double* d = disparity.ptr<double>(y);
        for (int x = 0; x < raw.cols; ++x) {
          // The sky code and 0 (no depth) carry no disparity: d = 0 is
          // invalid in DisparityToFlow.
          d[x] = r[x] == kSkyRaw || r[x] == 0
                     ? 0.0
                     : focal_baseline / (r[x] * kMetresPerRaw);
        }
      }
      const bool left = entry.kind == PairKind::kLeftToRight;
      sample.flow = DisparityToFlow(
          disparity, left ? StereoReference::kLeft : StereoReference::kRight);
      rule = kValidRuleStereo;
      extra["reference"] = left ? "left" : "right";
      extra["baseline"] = kBaseline;
      extra["focal_px"] = k0->fx;
      extra["disparity_source"] = "depth";
      extra["depth_unit"] = "cm";
    }
    CheckSameSize(image0.size,
                  sample.flow.flow.size(),
                  RelativeToRoot(root_, entry.image0));
    CheckSameSize(image1.size,
                  sample.flow.flow.size(),
                  RelativeToRoot(root_, entry.image1));
    FinalizeFlowField(sample.flow);
    sample.image0 = image0.bytes;
    sample.image1 = image1.bytes;
    sample.image0_ext = image0.ext;
    sample.image1_ext = image1.ext;
    sample.meta = BaseSampleMeta(entry.planned,
                                 entry.scene,
                                 entry.reverse_key,
                                 image0.size,
                                 image1.size,
                                 rule);
    for (auto it = extra.begin(); it != extra.end(); ++it) {
      sample.meta[it.key()] = it.value();
    }
    sample.meta["pass"] = entry.variation;
    sample.meta["camera"] = entry.camera0 == 0 ? "left" : "right";
    sample.meta["camera_folder"] = "Camera_" + std::to_string(entry.camera0);
    sample.meta["camera_model"] = "pinhole";
    // intrinsic.txt gives cx = 620.5 = (W - 1) / 2 for W = 1242: the
    // integer-centre convention of DESIGN.md §2, recorded as stored.
    if (k0 != nullptr) {
      sample.meta["K0"] = CameraMatrixJson(k0->fx, k0->fy, k0->cx, k0->cy);
      sample.meta["K1"] = CameraMatrixJson(k1->fx, k1->fy, k1->cx, k1->cy);
    }
    return sample;
  }

 private:
  fs::path root_;
};

// cam_from_world per (frame, camera) of extrinsic.txt; FileError naming it.
std::map<std::pair<int, int>, Rigid3d> ReadPoses(
    const fs::path& extrinsic_path) {
  std::map<std::pair<int, int>, Rigid3d> poses;
  for (const Vkitti2Extrinsics& row : ReadVkitti2Extrinsics(extrinsic_path)) {
    Rigid3d cam_from_world;
    try {
      cam_from_world = row.CamFromWorld();
    } catch (const std::invalid_argument& e) {
      throw FileError(extrinsic_path,
                      "frame " + std::to_string(row.frame) + " camera " +
                          std::to_string(row.camera) +
                          ": not a rigid world-to-camera matrix (" + e.what() +
                          ")");
    }
    if (!poses.emplace(std::make_pair(row.frame, row.camera), cam_from_world)
             .second) {
      throw FileError(extrinsic_path,
                      "frame " + std::to_string(row.frame) + " camera " +
                          std::to_string(row.camera) + " is listed twice");
    }
  }
  return poses;
}

std::unique_ptr<SampleSource> OpenVkitti2(const ReaderOptions& options) {
  CheckDatasetRoot(options.root, kDataset);
  const DatasetReader& reader = Vkitti2Reader();
  CheckChoice(kDataset, "split", options.split, reader.splits);
  CheckChoice(kDataset, "pass", options.pass, reader.passes);
  CheckChoice(kDataset, "camera", options.camera, reader.cameras);
  const fs::path& root = options.root;
  const std::string variation =
      options.pass.empty() ? std::string(reader.passes.front()) : options.pass;
  const fs::path rgb_base = KindBase(root, "rgb");
  const fs::path depth_base = KindBase(root, "depth");
  const fs::path forward_base = KindBase(root, "forwardFlow");
  const fs::path backward_base = KindBase(root, "backwardFlow");
  const fs::path textgt_base = KindBase(root, "textgt");
  static const std::regex scene_pattern("Scene[0-9]+");
  const std::vector<fs::path> scenes =
      ListDirectory(rgb_base, [](const std::string& name) {
        return std::regex_match(name, scene_pattern);
      });
  if (scenes.empty()) {
    throw FileError(root,
                    "holds no Virtual KITTI 2 scene (SceneXX/ under "
                    "vkitti_2.0.3_rgb/ or directly under the root)");
  }
  const uint64_t estimated_bytes = uint64_t{kWidth} * kHeight * 9 + 2 * 150000;
  std::vector<Vkitti2Entry> entries;
  for (const fs::path& scene_dir : scenes) {
    const std::string scene = scene_dir.filename().string();
    if (!options.split.empty() && options.split != scene) continue;
    const fs::path sequence = fs::path(scene) / variation;
    if (!IsDirectory(rgb_base / sequence)) continue;  // variation not here
    const auto intrinsics =
        LoadIntrinsics(textgt_base / sequence / "intrinsic.txt");
    auto rgb = [&](int camera, int frame, int width) {
      return rgb_base / sequence / "frames" / "rgb" /
             ("Camera_" + std::to_string(camera)) /
             ("rgb_" + Number(frame, width) + ".jpg");
    };
    auto relative = [&](const fs::path& path) {
      return RelativeToRoot(root, path);
    };
    const std::string prefix =
        std::string(kDataset) + "_" + scene + "_" + variation;
    auto base_entry = [&](PairKind kind, TaskKind task) {
      Vkitti2Entry e;
      e.kind = kind;
      e.scene = scene;
      e.variation = variation;
      e.intrinsics = intrinsics;
      e.planned.dataset = std::string(kDataset);
      e.planned.task = task;
      e.planned.estimated_bytes = estimated_bytes;
      return e;
    };
    for (int camera = 0; camera < 2; ++camera) {
      const std::string camera_folder = "Camera_" + std::to_string(camera);
      if (!options.camera.empty() && options.camera != camera_folder) {
        continue;
      }
      if (!options.WantsTask(TaskKind::kFlow)) continue;
      const fs::path forward_dir =
          forward_base / sequence / "frames" / "forwardFlow" / camera_folder;
      const fs::path backward_dir =
          backward_base / sequence / "frames" / "backwardFlow" / camera_folder;
      const auto forward = ListFrames(forward_dir, "flow_", ".png");
      const auto backward = ListFrames(backward_dir, "backwardFlow_", ".png");
      std::set<int> forward_frames, backward_frames;
      for (const auto& [f, w] : forward) forward_frames.insert(f);
      for (const auto& [f, w] : backward) backward_frames.insert(f);
      const std::string camera_prefix = prefix + "_" + camera_folder;
      auto key = [&](int a, int b, int width) {
        return MakeSampleKey(camera_prefix + "_" + Number(a, width) + "_" +
                             Number(b, width));
      };
      // Forward flow_<f>: f -> f + 1; backward backwardFlow_<f>: f -> f - 1
      // (unimatch pairs backwardFlow of frame i + 1 with images (i + 1, i)).
      for (const bool is_forward : {true, false}) {
        for (const auto& [f, width] : is_forward ? forward : backward) {
          const int target = is_forward ? f + 1 : f - 1;
          const fs::path file =
              is_forward ? forward_dir / ("flow_" + Number(f, width) + ".png")
                         : backward_dir /
                               ("backwardFlow_" + Number(f, width) + ".png");
          if (target < 0) {
            throw FileError(file, "backward flow of frame 0 has no target");
          }
          Vkitti2Entry e =
              base_entry(is_forward ? PairKind::kForward : PairKind::kBackward,
                         TaskKind::kFlow);
          e.camera0 = e.camera1 = camera;
          e.frame0 = f;
          e.frame1 = target;
          e.image0 = rgb(camera, f, width);
          e.image1 = rgb(camera, target, width);
          e.flow = file;
          e.planned.key = key(f, target, width);
          e.planned.source_paths = {
              relative(e.image0), relative(e.image1), relative(e.flow)};
          if ((is_forward ? backward_frames : forward_frames).count(target)) {
            e.reverse_key = key(target, f, width);
          }
          entries.push_back(std::move(e));
        }
      }
    }
    const fs::path depth_root = depth_base / sequence / "frames" / "depth";
    // Posed pairs of each camera: depth + extrinsic.txt + intrinsic.txt,
    // chosen by covisibility (core/pair_selection.h defaults, DESIGN.md §5).
    const fs::path extrinsic_path = textgt_base / sequence / "extrinsic.txt";
    if (options.WantsTask(TaskKind::kPosed) && intrinsics->present &&
        IsRegularFile(extrinsic_path)) {
      std::map<std::pair<int, int>, Rigid3d> poses;  // (frame, camera)
      std::optional<FileError> poses_error;
      try {
        poses = ReadPoses(extrinsic_path);
      } catch (const FileError& e) {
        poses_error = e;
      }
      for (int camera = 0; camera < 2; ++camera) {
        const std::string camera_folder = "Camera_" + std::to_string(camera);
        if (!options.camera.empty() && options.camera != camera_folder) {
          continue;
        }
        const fs::path depth_dir = depth_root / camera_folder;
        std::vector<std::pair<int, int>> frames;
        for (const auto& [f, width] : ListFrames(depth_dir, "depth_", ".png")) {
          if (IsRegularFile(rgb(camera, f, width)))
            frames.emplace_back(f, width);
        }
        const std::string camera_prefix =
            prefix + "_" + camera_folder + "_posed_";
        PlannedSample base =
            base_entry(PairKind::kPosed, TaskKind::kPosed).planned;
        std::vector<Rigid3d> cam_from_world;
        std::vector<const Vkitti2Intrinsics*> ks;
        try {
          if (poses_error) throw *poses_error;
          for (const auto& [f, width] : frames) {
            const auto it = poses.find({f, camera});
            if (it == poses.end()) {
              throw FileError(extrinsic_path,
                              "has no row for frame " + std::to_string(f) +
                                  " camera " + std::to_string(camera) +
                                  ", which has a depth map");
            }
            cam_from_world.push_back(it->second);
            ks.push_back(FindIntrinsics(*intrinsics, f, camera));
          }
        } catch (const FileError& e) {
          // No pose or camera, no posed pair of this camera: one reject
          // stands for them.
          PlannedSample planned = base;
          planned.key = MakeSampleKey(camera_prefix + "unreadable");
          planned.source_paths = {SourcePathForReject(root, e.path())};
          AppendPlanningRejects(
              entries,
              {PlanningReject(std::move(planned),
                              e,
                              "every posed pair of " + scene + "/" + variation +
                                  " " + camera_folder +
                                  " is dropped: its pairs cannot be known "
                                  "without this file, so this one reject "
                                  "stands for them")});
          continue;
        }
        auto depth_path = [&](int i) {
          return depth_dir /
                 ("depth_" + Number(frames[i].first, frames[i].second) +
                  ".png");
        };
        const PosedPairSelection selection = SelectPosedPairsOfReadableViews(
            static_cast<int>(frames.size()), [&](int i) {
              cv::Mat depth = ReadDepthMetres(depth_path(i));
              const PinholeCamera view_camera =
                  IntrinsicsCamera(*ks[i], depth.size());
              return PosedView{view_camera,
                               cam_from_world[i],
                               std::move(depth),
                               DepthKind::kPlanarZ};
            });
        for (const ScoredPair& pair : selection.pairs) {
          const auto& [a, wa] = frames[pair.frame0];
          const auto& [b, wb] = frames[pair.frame1];
          const std::string key_ab = MakeSampleKey(
              camera_prefix + Number(a, wa) + "_" + Number(b, wb));
          const std::string key_ba = MakeSampleKey(
              camera_prefix + Number(b, wb) + "_" + Number(a, wa));
          for (const bool forward : {true, false}) {
            const int i0 = forward ? pair.frame0 : pair.frame1;
            const int i1 = forward ? pair.frame1 : pair.frame0;
            Vkitti2Entry e = base_entry(PairKind::kPosed, TaskKind::kPosed);
            e.camera0 = e.camera1 = camera;
            e.frame0 = frames[i0].first;
            e.frame1 = frames[i1].first;
            e.image0 = rgb(camera, frames[i0].first, frames[i0].second);
            e.image1 = rgb(camera, frames[i1].first, frames[i1].second);
            e.depth = depth_path(i0);
            e.depth1 = depth_path(i1);
            e.cam1_from_cam0 =
                cam_from_world[i1] * cam_from_world[i0].Inverse();
            e.covisibility = pair.covisibility;
            e.planned.key = forward ? key_ab : key_ba;
            e.reverse_key = forward ? key_ba : key_ab;
            e.planned.source_paths = {relative(e.image0),
                                      relative(e.image1),
                                      relative(e.depth),
                                      relative(e.depth1),
                                      relative(extrinsic_path),
                                      relative(intrinsics->path)};
            entries.push_back(std::move(e));
          }
        }
        AppendPlanningRejects(
            entries,
            DroppedViewRejects(selection,
                               base,
                               root,
                               camera_prefix,
                               static_cast<int>(frames.size()),
                               [&](int i) {
                                 return Number(frames[i].first,
                                               frames[i].second);
                               }));
      }
    }
    if (!options.WantsTask(TaskKind::kStereo)) continue;
    const auto left_depth =
        ListFrames(depth_root / "Camera_0", "depth_", ".png");
    const auto right_depth =
        ListFrames(depth_root / "Camera_1", "depth_", ".png");
    std::map<int, int> frames;  // frame -> digit count
    std::set<int> has_left, has_right;
    for (const auto& [f, w] : left_depth) {
      frames[f] = w;
      has_left.insert(f);
    }
    for (const auto& [f, w] : right_depth) {
      frames[f] = w;
      has_right.insert(f);
    }
    for (const auto& [f, width] : frames) {
      const std::string l2r =
          MakeSampleKey(prefix + "_" + Number(f, width) + "_l2r");
      const std::string r2l =
          MakeSampleKey(prefix + "_" + Number(f, width) + "_r2l");
      for (const int camera : {0, 1}) {
        const std::string camera_folder = "Camera_" + std::to_string(camera);
        if ((camera == 0 ? has_left : has_right).count(f) == 0) continue;
        if (!options.camera.empty() && options.camera != camera_folder) {
          continue;
        }
        Vkitti2Entry e = base_entry(
            camera == 0 ? PairKind::kLeftToRight : PairKind::kRightToLeft,
            TaskKind::kStereo);
        e.camera0 = camera;
        e.camera1 = 1 - camera;
        e.frame0 = e.frame1 = f;
        e.image0 = rgb(camera, f, width);
        e.image1 = rgb(1 - camera, f, width);
        e.depth =
            depth_root / camera_folder / ("depth_" + Number(f, width) + ".png");
        e.planned.key = camera == 0 ? l2r : r2l;
        e.planned.source_paths = {
            relative(e.image0), relative(e.image1), relative(e.depth)};
        if (intrinsics->present) {
          e.planned.source_paths.push_back(relative(intrinsics->path));
        }
        if (has_left.count(f) && has_right.count(f)) {
          e.reverse_key = camera == 0 ? r2l : l2r;
        }
        entries.push_back(std::move(e));
      }
    }
  }
  if (entries.empty()) {
    throw FileError(root,
                    "holds no Virtual KITTI 2 sample for variation '" +
                        variation +
                        "' and the selected tasks, scene and camera (flow "
                        "needs frames/forwardFlow or frames/backwardFlow, "
                        "stereo frames/depth, posed frames/depth with "
                        "intrinsic.txt and extrinsic.txt)");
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
      {"pass", variation},
      {"camera", options.camera},
      {"posed",
       {{"window", selection.window},
        {"min_covisibility", selection.min_covisibility},
        {"max_covisibility", selection.max_covisibility},
        {"pairs_per_frame", selection.pairs_per_frame},
        {"occlusion_threshold", kPosedOcclusionThreshold}}},
  };
  return std::make_unique<Vkitti2Source>(
      root, std::move(entries), std::move(byte_options));
}

// ---------------------------------------------------------------------------
// Synthetic generator.

// Planar depth in centimetres, clipped to the sky code as the renderer's far
// plane at 655.35 m does.
Bytes EncodeDepthPng(const cv::Mat& depth) {
  cv::Mat raw(depth.size(), CV_16UC1);
  for (int y = 0; y < depth.rows; ++y) {
    const float* z = depth.ptr<float>(y);
    uint16_t* r = raw.ptr<uint16_t>(y);
    for (int x = 0; x < depth.cols; ++x) {
      const double cm = static_cast<double>(z[x]) / kMetresPerRaw;
      r[x] = std::isfinite(cm) && cm < kSkyRaw
                 ? static_cast<uint16_t>(std::lround(std::max(cm, 1.0)))
                 : kSkyRaw;
    }
  }
  return EncodePng(raw);
}

// Flow where the surface point lies in front of camera 1 (dense, as Virtual
// KITTI 2 ships it, out-of-view and occluded targets included); B = 0 only
// where the flow is undefined.
Bytes EncodeFlow(const CorrespondenceResult& gt) {
  FlowField field;
  gt.flow.convertTo(field.flow, CV_32FC2);
  field.valid.create(gt.flow.size(), CV_8UC1);
  for (int y = 0; y < field.valid.rows; ++y) {
    const uint8_t* status = gt.status.ptr<uint8_t>(y);
    uint8_t* valid = field.valid.ptr<uint8_t>(y);
    for (int x = 0; x < field.valid.cols; ++x) {
      const auto s = static_cast<CorrespondenceStatus>(status[x]);
      const bool defined = s != CorrespondenceStatus::kNoDepth &&
                           s != CorrespondenceStatus::kBehindTarget;
      valid[x] = defined ? kValid : kInvalid;
      if (!defined) field.flow.at<cv::Vec2f>(y, x) = cv::Vec2f(0, 0);
    }
  }
  return EncodeVkitti2FlowPng(field);
}

void WriteFile(const fs::path& path, const Bytes& bytes) {
  fs::create_directories(path.parent_path());
  WriteFileBytes(path, bytes);
}

}  // namespace

SynthTrajectoryOptions Vkitti2SynthMotion() {
  SynthTrajectoryOptions motion;
  motion.step = 0.25;
  motion.turn_degrees = 2.0;
  return motion;
}

namespace {

void SynthVkitti2(const SynthOptions& options) {
  if (options.sequences < 1 || options.frames < 2) {
    throw std::invalid_argument(
        "synth vkitti2 needs at least 1 sequence and 2 frames");
  }
  if (options.sequences > 50) {
    throw std::invalid_argument(
        "synth vkitti2 has 5 scenes x 10 variations (at most 50 sequences)");
  }
  const Scene scene = MakeSynthScene(options.seed);
  PinholeCamera camera;
  camera.width = kWidth;
  camera.height = kHeight;
  camera.fx = camera.fy = kFocal;
  camera.cx = kCx;
  camera.cy = kCy;
  const fs::path& out = options.out;
  SynthFrames frames_written(options,
                             static_cast<uint64_t>(options.sequences) *
                                 static_cast<uint64_t>(options.frames));
  for (int s = 0; s < options.sequences; ++s) {
    const fs::path sequence =
        fs::path(kScenes[s % 5]) / kVariations[(s / 5) % 10];
    auto frames_dir = [&](const std::string& kind) {
      return out / (kVersionedPrefix + kind) / sequence / "frames" / kind;
    };
    // Steps of 0.25 m and 2 degrees: flows of tens of pixels, and frames far
    // enough apart that posed pairs have covisibility inside the default
    // selection range [0.4, 0.95].
    const std::vector<Rigid3d> poses =
        SynthTrajectory(options.seed, s, options.frames, Vkitti2SynthMotion());
    std::vector<std::vector<RayCastCamera>> cameras(2);  // [Camera_k][frame]
    std::vector<Vkitti2Intrinsics> intrinsic_rows;
    std::vector<Vkitti2Extrinsics> extrinsic_rows;
    for (int f = 0; f < options.frames; ++f) {
      StereoRig rig;
      rig.camera = camera;
      rig.left_from_world = poses[f];
      rig.baseline = kBaseline;
      cameras[0].push_back(rig.Left());
      cameras[1].push_back(rig.Right());
      for (int k = 0; k < 2; ++k) {
        const RayCastCamera& cam = cameras[k].back();
        const RenderResult render = Render(scene, cam);
        const std::string folder = "Camera_" + std::to_string(k);
        const std::string number = Number(f, 5);
        WriteFile(frames_dir("rgb") / folder / ("rgb_" + number + ".jpg"),
                  EncodeJpeg(render.image));
        WriteFile(frames_dir("depth") / folder / ("depth_" + number + ".png"),
                  EncodeDepthPng(render.depth));
        intrinsic_rows.push_back({f, k, kFocal, kFocal, kCx, kCy});
        extrinsic_rows.push_back({f, k, cam.cam_from_world().ToMatrix()});
      }
      frames_written.Written();
    }
    for (int k = 0; k < 2; ++k) {
      const std::string folder = "Camera_" + std::to_string(k);
      for (int f = 0; f + 1 < options.frames; ++f) {
        WriteFile(frames_dir("forwardFlow") / folder /
                      ("flow_" + Number(f, 5) + ".png"),
                  EncodeFlow(
                      Correspondence(scene, cameras[k][f], cameras[k][f + 1])));
        WriteFile(frames_dir("backwardFlow") / folder /
                      ("backwardFlow_" + Number(f + 1, 5) + ".png"),
                  EncodeFlow(
                      Correspondence(scene, cameras[k][f + 1], cameras[k][f])));
      }
    }
    // Rows ordered by frame, then camera, as the shipped files.
    const fs::path textgt =
        out / (std::string(kVersionedPrefix) + "textgt") / sequence;
    fs::create_directories(textgt);
    std::ostringstream intrinsic;
    WriteVkitti2Intrinsics(intrinsic, intrinsic_rows);
    WriteFileBytes(textgt / "intrinsic.txt", AsBytes(intrinsic.str()));
    std::ostringstream extrinsic;
    WriteVkitti2Extrinsics(extrinsic, extrinsic_rows);
    WriteFileBytes(textgt / "extrinsic.txt", AsBytes(extrinsic.str()));
  }
}

}  // namespace

const DatasetReader& Vkitti2Reader() {
  static const DatasetReader reader{
      OpenVkitti2,
      SynthVkitti2,
      {"Scene01", "Scene02", "Scene06", "Scene18", "Scene20"},
      {"clone",
       "15-deg-left",
       "15-deg-right",
       "30-deg-left",
       "30-deg-right",
       "fog",
       "morning",
       "overcast",
       "rain",
       "sunset"},
      {"Camera_0", "Camera_1"},
      "docs/datasets/vkitti2.md",
      {TaskKind::kFlow, TaskKind::kStereo, TaskKind::kPosed}};
  return reader;
}

}  // namespace panconvert
