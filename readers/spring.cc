#include "readers/spring.h"

#include "core/disparity.h"
#include "formats/array.h"
#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/hdf5_dataset.h"
#include "formats/image.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <stdexcept>
#include <string>
#include <system_error>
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

const std::vector<std::string_view>& Splits() {
  static const std::vector<std::string_view> splits = {"train"};
  return splits;
}
const std::vector<std::string_view>& Cameras() {
  static const std::vector<std::string_view> cameras = {"left", "right"};
  return cameras;
}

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

class SpringSource : public EntrySampleSource<SpringEntry> {
 public:
  SpringSource(std::vector<SpringEntry> entries,
               nlohmann::json byte_options,
               fs::path root)
      : EntrySampleSource(std::move(entries), std::move(byte_options)),
        root_(std::move(root)) {}

 protected:
  Sample ConvertEntry(const SpringEntry& entry) const override {
    SampleImage image0 = ReadSampleImage(entry.image0);
    SampleImage image1 = ReadSampleImage(entry.image1);
    CheckSameSize(image1.size, image0.size, entry.planned.key + " img1");
    const bool stereo = entry.kind == SpringKind::kStereo;
    const bool left = entry.camera == "left";
    FlowField field;
    if (stereo) {
      const cv::Mat disparity =
          Subsample2x(ReadSpringDisparity(entry.ground_truth),
                      image0.size,
                      entry.ground_truth);
      // Stored positive for both cameras; the left view's flow to the right
      // is (-d, 0), the right view's to the left (+d, 0) (dataloader.py:
      // "left-to-right disparity should be negative, which is not encoded").
      // d = 0 is sky at infinite depth: valid zero flow.
      DisparityToFlowOptions rule;
      rule.zero_is_valid = true;
      field = DisparityToFlow(
          disparity,
          left ? StereoReference::kLeft : StereoReference::kRight,
          rule);
    } else {
      field.flow = Subsample2x(
          ReadSpringFlow(entry.ground_truth), image0.size, entry.ground_truth);
      field.valid = cv::Mat(image0.size, CV_8UC1, cv::Scalar(kValid));
    }
    // NaN (no ground truth) and |u|, |v| >= flow_bound_px become invalid here.
    FinalizeFlowField(field);

    Sample sample = MakeSample(entry.planned,
                               "train",
                               entry.reverse_key,
                               std::move(image0),
                               std::move(image1),
                               std::move(field),
                               stereo ? kStereoValidRule : kFlowValidRule);
    nlohmann::json& meta = sample.meta;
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
    if (!entry.intrinsics.empty()) {
      const SpringIntrinsics k0 =
          IntrinsicsOfFrame(entry.intrinsics, entry.frame0);
      const SpringIntrinsics k1 =
          IntrinsicsOfFrame(entry.intrinsics, entry.frame1);
      // intrinsics.txt as stored (its pixel origin is not documented).
      meta["K0"] = CameraMatrixJson(k0.fx, k0.fy, k0.cx, k0.cy);
      meta["K1"] = CameraMatrixJson(k1.fx, k1.fy, k1.cx, k1.cy);
      meta["intrinsics_source"] = RelativeToRoot(root_, entry.intrinsics);
      if (stereo) meta["focal_px"] = k0.fx;
    } else {
      meta["intrinsics"] =
          "absent: cam_data/intrinsics.txt not found, no K0/K1/focal_px";
    }
    if (stereo) {
      meta["reference"] = entry.camera;
      meta["disparity_source"] = "disparity";
      meta["baseline"] = kBaseline;
      meta["baseline_unit"] = "m";
      // Orthoparallel rig: the right camera is the left one moved by the
      // baseline along +x, so X_right = X_left - (B, 0, 0).
      Rigid3d cam1_from_cam0;
      cam1_from_cam0.translation =
          Vector3d(left ? -kBaseline : kBaseline, 0, 0);
      meta["T_10"] = PoseMatrixJson(cam1_from_cam0);
      meta["pose_unit"] = "m";
    } else {
      meta["direction"] = entry.kind == SpringKind::kForward ? "FW" : "BW";
    }
    return sample;
  }

 private:
  fs::path root_;
};

std::unique_ptr<SampleSource> OpenSpring(const ReaderOptions& options) {
  CheckDatasetRoot(options.root, kDataset);
  if (options.tasks.count(TaskKind::kPosed) > 0) {
    throw std::invalid_argument(
        "spring: posed pairs are not offered (extrinsics.txt's convention is "
        "unconfirmed); use --tasks flow,stereo");
  }
  CheckChoice(kDataset, "split", options.split, Splits());
  CheckChoice(kDataset, "pass", options.pass, {});
  CheckChoice(kDataset, "camera", options.camera, Cameras());
  const fs::path train = options.root / "train";
  if (!IsDirectory(train)) {
    throw FileError(options.root,
                    "holds no train/ folder (Spring layout: "
                    "train/<scene>/frame_left/frame_left_0001.png, "
                    "flow_FW_left/flow_FW_left_0001.flo5, "
                    "disp1_left/disp1_left_0001.dsp5; the test split ships "
                    "no ground truth)");
  }
  const bool want_flow = options.WantsTask(TaskKind::kFlow);
  const bool want_stereo = options.WantsTask(TaskKind::kStereo);
  std::vector<std::string> cameras = {"left", "right"};
  if (!options.camera.empty()) cameras = {options.camera};

  std::vector<SpringEntry> entries;
  for (const fs::path& scene_dir : ListDirectory(train)) {
    if (!IsDirectory(scene_dir)) continue;
    const std::string scene = scene_dir.filename().string();
    const fs::path intrinsics = scene_dir / "cam_data" / "intrinsics.txt";
    const bool has_intrinsics = IsRegularFile(intrinsics);
    std::map<std::string, std::set<int>> images;
    for (const std::string cam : {"left", "right"}) {
      images[cam] =
          FramesIn(scene_dir / ("frame_" + cam), "frame_" + cam + "_", ".png");
    }
    auto image = [&](const std::string& cam, int frame) {
      return scene_dir / ("frame_" + cam) /
             ("frame_" + cam + "_" + Frame4(frame) + ".png");
    };
    const std::string stem = "spring_" + scene + "_";
    for (const std::string& cam : cameras) {
      const std::set<int>& frames = images[cam];
      auto add = [&](SpringKind kind,
                     int frame0,
                     int frame1,
                     const std::string& other_camera,
                     const fs::path& gt,
                     const std::string& key,
                     const std::string& reverse_key) {
        SpringEntry entry;
        entry.kind = kind;
        entry.scene = scene;
        entry.camera = cam;
        entry.frame0 = frame0;
        entry.frame1 = frame1;
        entry.image0 = image(cam, frame0);
        entry.image1 = image(other_camera, frame1);
        entry.ground_truth = gt;
        if (has_intrinsics) entry.intrinsics = intrinsics;
        entry.reverse_key = reverse_key;
        entry.planned.key = MakeSampleKey(key);
        entry.planned.dataset = std::string(kDataset);
        entry.planned.task =
            kind == SpringKind::kStereo ? TaskKind::kStereo : TaskKind::kFlow;
        entry.planned.source_paths = {
            RelativeToRoot(options.root, entry.image0),
            RelativeToRoot(options.root, entry.image1),
            RelativeToRoot(options.root, gt)};
        if (has_intrinsics) {
          entry.planned.source_paths.push_back(
              RelativeToRoot(options.root, intrinsics));
        }
        // Two ~3.5 MB full-HD PNGs + float32 flow + mask of 1920x1080.
        entry.planned.estimated_bytes = 7000000 + 1920ull * 1080 * 9;
        entries.push_back(std::move(entry));
      };
      if (want_flow) {
        const std::string fw = "flow_FW_" + cam, bw = "flow_BW_" + cam;
        const std::set<int> forward =
            FramesIn(scene_dir / fw, fw + "_", ".flo5");
        const std::set<int> backward =
            FramesIn(scene_dir / bw, bw + "_", ".flo5");
        auto key = [&](int a, int b) {
          return stem + cam + "_" + Frame4(a) + "_" + Frame4(b);
        };
        for (const int f : frames) {
          // FW of frame F (F -> F+1) and BW of frame F+1 (F+1 -> F) are each
          // other's reverse.
          if (forward.count(f) && frames.count(f + 1)) {
            const bool reverse = backward.count(f + 1) > 0;
            add(SpringKind::kForward,
                f,
                f + 1,
                cam,
                scene_dir / fw / (fw + "_" + Frame4(f) + ".flo5"),
                key(f, f + 1),
                reverse ? key(f + 1, f) : "");
          }
          if (backward.count(f) && frames.count(f - 1)) {
            const bool reverse = forward.count(f - 1) > 0;
            add(SpringKind::kBackward,
                f,
                f - 1,
                cam,
                scene_dir / bw / (bw + "_" + Frame4(f) + ".flo5"),
                key(f, f - 1),
                reverse ? key(f - 1, f) : "");
          }
        }
      }
      if (want_stereo) {
        const std::string other = cam == "left" ? "right" : "left";
        const std::string disp = "disp1_" + cam;
        const std::string other_disp = "disp1_" + other;
        const std::set<int> disparities =
            FramesIn(scene_dir / disp, disp + "_", ".dsp5");
        const std::set<int> other_disparities =
            FramesIn(scene_dir / other_disp, other_disp + "_", ".dsp5");
        const std::string suffix = cam == "left" ? "_l2r" : "_r2l";
        const std::string other_suffix = cam == "left" ? "_r2l" : "_l2r";
        for (const int f : frames) {
          if (!disparities.count(f) || !images[other].count(f)) continue;
          add(SpringKind::kStereo,
              f,
              f,
              other,
              scene_dir / disp / (disp + "_" + Frame4(f) + ".dsp5"),
              stem + Frame4(f) + suffix,
              other_disparities.count(f) ? stem + Frame4(f) + other_suffix
                                         : "");
        }
      }
    }
  }
  if (entries.empty()) {
    throw FileError(train,
                    "holds no Spring ground truth for the selected tasks and "
                    "cameras (train/<scene>/flow_{FW,BW}_<camera>/*.flo5 or "
                    "disp1_<camera>/*.dsp5 beside frame_<camera>/*.png)");
  }
  ApplyLimit(entries, options.limit);
  nlohmann::json tasks = nlohmann::json::array();
  if (want_flow) tasks.push_back("flow");
  if (want_stereo) tasks.push_back("stereo");
  nlohmann::json byte_options = {
      {"tasks", tasks},
      {"split", "train"},
      {"camera", options.camera.empty() ? "left,right" : options.camera},
      {"limit", options.limit},
  };
  return std::make_unique<SpringSource>(
      std::move(entries), std::move(byte_options), options.root);
}

// ---------------------------------------------------------------------------
// Synth.

void CreateFolder(const fs::path& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) throw FileError(dir, "cannot create folder: " + error.message());
}

// The synth rig at image resolution (a small stand-in for Spring's 1920x1080;
// the reader takes the intrinsics from intrinsics.txt).
PinholeCamera SynthImageCamera() {
  PinholeCamera camera;
  camera.width = 160;
  camera.height = 120;
  camera.fx = camera.fy = 150.0;
  camera.cx = 79.5;
  camera.cy = 59.5;
  return camera;
}

// The same camera sampled at twice the resolution: image position u
// (integer-centre) is GT position 2u + 0.5.
PinholeCamera GroundTruthCamera(const PinholeCamera& image) {
  PinholeCamera camera = image;
  camera.width = 2 * image.width;
  camera.height = 2 * image.height;
  camera.fx = 2.0 * image.fx;
  camera.fy = 2.0 * image.fy;
  camera.cx = 2.0 * image.cx + 0.5;
  camera.cy = 2.0 * image.cy + 0.5;
  return camera;
}

// Spring's flow GT is dense: every pixel whose point lies in front of the
// target camera has its flow (occluded and out-of-view included). Sky (no
// hit) is at infinite distance: its flow is the rotation's, from the ray
// direction. Returns the 2x flow in IMAGE pixel units (GT pixels / 2), NaN
// where the point is behind the target camera.
cv::Mat DenseFlowGroundTruth(const Scene& scene,
                             const RayCastCamera& camera0,
                             const RayCastCamera& camera1,
                             const PinholeCamera& k1) {
  const CorrespondenceResult result = Correspondence(scene, camera0, camera1);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  cv::Mat flow(result.flow.size(), CV_32FC2, cv::Scalar(nan, nan));
  for (int y = 0; y < flow.rows; ++y) {
    for (int x = 0; x < flow.cols; ++x) {
      const auto status =
          static_cast<CorrespondenceStatus>(result.status.at<uint8_t>(y, x));
      cv::Vec2d f;
      if (status == CorrespondenceStatus::kValid ||
          status == CorrespondenceStatus::kOutOfView ||
          status == CorrespondenceStatus::kOccluded) {
        f = result.flow.at<cv::Vec2d>(y, x);
      } else if (status == CorrespondenceStatus::kNoDepth) {
        const Vector3d d =
            camera1.cam_from_world().rotation * camera0.Ray(x, y).world;
        if (!(d.z() > 0.0)) continue;
        f = cv::Vec2d(k1.fx * d.x() / d.z() + k1.cx - x,
                      k1.fy * d.y() / d.z() + k1.cy - y);
      } else {
        continue;
      }
      flow.at<cv::Vec2f>(y, x) = cv::Vec2f(static_cast<float>(f[0] / 2.0),
                                           static_cast<float>(f[1] / 2.0));
    }
  }
  return flow;
}

// disp1 of one view at 2x: d in image pixels wherever the ray hits (occluded
// and out-of-view included), 0 for sky (infinite depth), as Spring stores.
cv::Mat DisparityGroundTruth(const Scene& scene,
                             const StereoRig& rig,
                             StereoReference reference) {
  const StereoResult stereo = StereoDisparity(scene, rig, reference);
  const cv::Mat& flow = stereo.correspondence.flow;
  cv::Mat disparity(flow.size(), CV_32FC1, cv::Scalar(0));
  const double sign = reference == StereoReference::kLeft ? -1.0 : 1.0;
  for (int y = 0; y < flow.rows; ++y) {
    for (int x = 0; x < flow.cols; ++x) {
      const auto status = static_cast<CorrespondenceStatus>(
          stereo.correspondence.status.at<uint8_t>(y, x));
      if (status == CorrespondenceStatus::kValid ||
          status == CorrespondenceStatus::kOutOfView ||
          status == CorrespondenceStatus::kOccluded) {
        disparity.at<float>(y, x) =
            static_cast<float>(sign * flow.at<cv::Vec2d>(y, x)[0] / 2.0);
      }
    }
  }
  return disparity;
}

void SynthSpring(const SynthOptions& options) {
  if (options.out.empty()) {
    throw std::invalid_argument("synth spring: --out is required");
  }
  if (options.sequences < 1 || options.frames < 2 || options.frames > 9999 ||
      options.sequences > 9999) {
    throw std::invalid_argument(
        "synth spring needs 1..9999 sequences and 2..9999 frames");
  }
  const Scene scene = MakeSynthScene(options.seed);
  const PinholeCamera image_camera = SynthImageCamera();
  StereoRig image_rig, gt_rig;
  image_rig.camera = image_camera;
  image_rig.baseline = kBaseline;
  gt_rig.camera = GroundTruthCamera(image_camera);
  gt_rig.baseline = kBaseline;
  SynthFrames frames_written(options,
                             static_cast<uint64_t>(options.sequences) *
                                 static_cast<uint64_t>(options.frames));
  for (int s = 0; s < options.sequences; ++s) {
    const fs::path dir = options.out / "train" / Frame4(s + 1);
    const std::vector<Rigid3d> poses =
        SynthTrajectory(options.seed, s, options.frames);
    const std::string cams[2] = {"left", "right"};
    for (const std::string& cam : cams) {
      for (const std::string& folder : {"frame_" + cam,
                                        "flow_FW_" + cam,
                                        "flow_BW_" + cam,
                                        "disp1_" + cam}) {
        CreateFolder(dir / folder);
      }
    }
    CreateFolder(dir / "cam_data");
    auto rig_at = [&](StereoRig rig, int f) {
      rig.left_from_world = poses[f];
      return rig;
    };
    for (int f = 0; f < options.frames; ++f) {
      const std::string frame = Frame4(f + 1);
      const StereoRig image = rig_at(image_rig, f);
      const StereoRig gt = rig_at(gt_rig, f);
      WritePng(dir / "frame_left" / ("frame_left_" + frame + ".png"),
               Render(scene, image.Left()).image);
      WritePng(dir / "frame_right" / ("frame_right_" + frame + ".png"),
               Render(scene, image.Right()).image);
      // The authors write gzip level 5 (flow_IO.py writeFlo5File).
      WriteHdf5Dataset(
          dir / "disp1_left" / ("disp1_left_" + frame + ".dsp5"),
          "disparity",
          ArrayFromMat(DisparityGroundTruth(scene, gt, StereoReference::kLeft)),
          5);
      WriteHdf5Dataset(dir / "disp1_right" / ("disp1_right_" + frame + ".dsp5"),
                       "disparity",
                       ArrayFromMat(DisparityGroundTruth(
                           scene, gt, StereoReference::kRight)),
                       5);
      for (int side = 0; side < 2; ++side) {
        const std::string& cam = cams[side];
        auto view = [&](int g) {
          const StereoRig r = rig_at(gt_rig, g);
          return side == 0 ? r.Left() : r.Right();
        };
        if (f + 1 < options.frames) {
          const std::string name = "flow_FW_" + cam;
          WriteHdf5Dataset(dir / name / (name + "_" + frame + ".flo5"),
                           "flow",
                           ArrayFromMat(DenseFlowGroundTruth(
                               scene, view(f), view(f + 1), gt_rig.camera)),
                           5);
        }
        if (f > 0) {
          const std::string name = "flow_BW_" + cam;
          WriteHdf5Dataset(dir / name / (name + "_" + frame + ".flo5"),
                           "flow",
                           ArrayFromMat(DenseFlowGroundTruth(
                               scene, view(f), view(f - 1), gt_rig.camera)),
                           5);
        }
      }
      frames_written.Written();
    }
    const std::vector<SpringIntrinsics> rows(
        options.frames,
        {image_camera.fx, image_camera.fy, image_camera.cx, image_camera.cy});
    const fs::path intrinsics = dir / "cam_data" / "intrinsics.txt";
    std::ofstream out(intrinsics);
    WriteSpringIntrinsics(out, rows);
    if (!out) throw FileError(intrinsics, "cannot write");
  }
}

}  // namespace

const DatasetReader& SpringReader() {
  static const DatasetReader reader{&OpenSpring,
                                    &SynthSpring,
                                    Splits(),
                                    {},
                                    Cameras(),
                                    "docs/datasets/spring.md",
                                    {TaskKind::kFlow, TaskKind::kStereo}};
  return reader;
}

}  // namespace panconvert
