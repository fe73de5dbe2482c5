#include "readers/booster.h"

#include "core/disparity.h"
#include "formats/array.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/npy.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <opencv2/core/persistence.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr std::string_view kDataset = "booster";
constexpr std::string_view kValidRule =
    "disparity .npy finite and > 0 (0 = no ground truth, as the authors' "
    "evaluation keeps gt > 0) and < flow_bound_px; occluded pixels "
    "(mask_00.png = "
    "0) stay valid and are counted in nonoccluded_pixels";

const std::vector<std::string_view>& Splits() {
  static const std::vector<std::string_view> splits = {"train"};
  return splits;
}
const std::vector<std::string_view>& Cameras() {
  static const std::vector<std::string_view> cameras = {"left", "right"};
  return cameras;
}

// "im<k>.png" -> k; -1 for any other name.
int IlluminationOf(const std::string& name) {
  if (name.size() < 7 || name.compare(0, 2, "im") != 0 ||
      name.compare(name.size() - 4, 4, ".png") != 0) {
    return -1;
  }
  const std::string digits = name.substr(2, name.size() - 6);
  if (digits.empty() || digits.size() > 6) return -1;
  for (const char c : digits) {
    if (!std::isdigit(static_cast<unsigned char>(c))) return -1;
  }
  return std::stoi(digits);
}

struct BoosterCalib {
  Matrix3d k0 = Matrix3d::Identity();  // proj_matL
  Matrix3d k1 = Matrix3d::Identity();  // proj_matR, else proj_matL
  bool k1_from_right = false;
  double baseline_mm = 0.0;  // baselineLR
};

Matrix3d FirstBlock3x3(const cv::FileNode& node,
                       const fs::path& path,
                       const std::string& name) {
  cv::Mat m;
  try {
    node >> m;
  } catch (const cv::Exception& e) {
    throw FileError(path, "node '" + name + "' is not a matrix: " + e.msg);
  }
  if (m.empty() || m.rows < 3 || m.cols < 3 || m.channels() != 1) {
    throw FileError(path,
                    "node '" + name + "' must be a matrix of at least 3x3");
  }
  m.convertTo(m, CV_64F);
  Matrix3d k;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      k(r, c) = m.at<double>(r, c);
      if (!std::isfinite(k(r, c))) {
        throw FileError(path, "node '" + name + "' is not finite");
      }
    }
  }
  if (!(k(0, 0) > 0.0) || !(k(1, 1) > 0.0)) {
    throw FileError(path, "node '" + name + "' has no positive focal length");
  }
  return k;
}

// calib_00-02.xml, OpenCV FileStorage, as CVLAB-Unibo/Depth4ToM-code
// utils.py read_calib_xml reads it: proj_matL[:3, :3] = K, baselineLR in mm.
BoosterCalib ReadBoosterCalib(const fs::path& path) {
  if (!IsRegularFile(path)) throw FileError(path, "does not exist");
  cv::FileStorage storage;
  try {
    storage.open(path.string(), cv::FileStorage::READ);
  } catch (const cv::Exception& e) {
    throw FileError(path, "is not an OpenCV FileStorage file: " + e.msg);
  }
  if (!storage.isOpened()) {
    throw FileError(path, "cannot be opened as OpenCV FileStorage");
  }
  BoosterCalib calib;
  const cv::FileNode left = storage["proj_matL"];
  if (left.empty()) throw FileError(path, "has no node 'proj_matL'");
  calib.k0 = FirstBlock3x3(left, path, "proj_matL");
  const cv::FileNode right = storage["proj_matR"];
  calib.k1_from_right = !right.empty();
  calib.k1 =
      calib.k1_from_right ? FirstBlock3x3(right, path, "proj_matR") : calib.k0;
  const cv::FileNode baseline = storage["baselineLR"];
  if (baseline.empty()) throw FileError(path, "has no node 'baselineLR'");
  if (!baseline.isReal() && !baseline.isInt()) {
    throw FileError(path, "node 'baselineLR' is not a number");
  }
  calib.baseline_mm = baseline.real();
  if (!std::isfinite(calib.baseline_mm) || calib.baseline_mm <= 0.0) {
    throw FileError(path, "node 'baselineLR' must be a positive number (mm)");
  }
  return calib;
}

struct BoosterEntry {
  PlannedSample planned;
  SourcePath image0, image1, disparity, mask, calib;  // mask may be empty
  StereoReference reference = StereoReference::kLeft;
  std::string scene;
  int illumination = 0;
  std::string reverse_key;
};

class BoosterSource : public EntrySampleSource<BoosterEntry> {
 public:
  using EntrySampleSource::EntrySampleSource;

 protected:
  Sample ConvertEntry(const BoosterEntry& entry) const override {
    const Array array = ReadNpy(entry.disparity);
    if (array.shape.size() != 2 || DTypeKind(array.dtype) != 'f') {
      throw FileError(entry.disparity,
                      "holds a " + std::string(DTypeName(array.dtype)) + " " +
                          array.ShapeString() +
                          " array, expected an HxW float disparity");
    }
    // CV_64F keeps float32 and float64 values exactly.
    const cv::Mat disparity = ArrayToMat(array, entry.disparity, CV_64F);
    FlowField field = DisparityToFlow(disparity, entry.reference);
    // Already final (DisparityToFlow holds FinalizeFlowField's rules).
    const cv::Size size = field.flow.size();
    const BoosterCalib calib = ReadBoosterCalib(entry.calib);
    SampleImage image0 = ReadSampleImage(entry.image0);
    SampleImage image1 = ReadSampleImage(entry.image1);
    CheckSameSize(image0.size, size, entry.planned.key + " img0");
    CheckSameSize(image1.size, size, entry.planned.key + " img1");
    int64_t nonoccluded = -1;
    if (!entry.mask.empty()) {
      const cv::Mat mask = ReadImage(entry.mask, cv::IMREAD_GRAYSCALE);
      CheckSameSize(mask.size(), size, entry.planned.key + " mask_00.png");
      nonoccluded = cv::countNonZero(mask);
    }

    const bool left = entry.reference == StereoReference::kLeft;
    const Matrix3d& k0 = left ? calib.k0 : calib.k1;
    const Matrix3d& k1 = left ? calib.k1 : calib.k0;
    const double baseline = calib.baseline_mm / 1000.0;
    Sample sample = MakeSample(entry.planned,
                               "train",
                               entry.reverse_key,
                               std::move(image0),
                               std::move(image1),
                               std::move(field),
                               kValidRule);
    nlohmann::json& meta = sample.meta;
    meta["role"] = "evaluation";
    meta["scene"] = entry.scene;
    meta["illumination"] = entry.illumination;
    meta["setting"] = "balanced";
    meta["camera"] = left ? "left" : "right";
    meta["reference"] = left ? "left" : "right";
    meta["disparity_source"] = "disparity";
    meta["camera_model"] = "pinhole";
    meta["K0"] = CameraMatrixJson(k0(0, 0), k0(1, 1), k0(0, 2), k0(1, 2));
    meta["K1"] = CameraMatrixJson(k1(0, 0), k1(1, 1), k1(0, 2), k1(1, 2));
    if (!calib.k1_from_right) {
      meta["K1_source"] = "proj_matL (calib_00-02.xml has no proj_matR)";
    }
    meta["focal_px"] = k0(0, 0);
    meta["baseline"] = baseline;
    meta["baseline_unit"] = "m";
    Rigid3d cam1_from_cam0;
    cam1_from_cam0.translation = Vector3d(left ? -baseline : baseline, 0, 0);
    meta["T_10"] = PoseMatrixJson(cam1_from_cam0);
    meta["pose_unit"] = "m";
    if (nonoccluded >= 0) meta["nonoccluded_pixels"] = nonoccluded;
    return sample;
  }
};

std::unique_ptr<SampleSource> OpenBooster(const ReaderOptions& options) {
  CheckDatasetRoot(options.root, kDataset);
  if (options.tasks.count(TaskKind::kPosed) > 0 ||
      (!options.tasks.empty() && !options.WantsTask(TaskKind::kStereo))) {
    throw std::invalid_argument(
        "booster ships stereo disparity only; use --tasks stereo");
  }
  CheckChoice(kDataset, "split", options.split, Splits());
  CheckChoice(kDataset, "pass", options.pass, {});
  CheckChoice(kDataset, "camera", options.camera, Cameras());
  const fs::path balanced = options.root / "train" / "balanced";
  if (!IsDirectory(balanced)) {
    throw FileError(options.root,
                    "holds no train/balanced/ folder (Booster layout: "
                    "train/balanced/<scene>/camera_00/im0.png, "
                    "camera_02/im0.png, disp_00.npy, calib_00-02.xml)");
  }
  const bool want_left = options.camera.empty() || options.camera == "left";
  const bool want_right = options.camera.empty() || options.camera == "right";
  std::vector<BoosterEntry> entries;
  for (const fs::path& scene_dir : ListDirectory(balanced)) {
    if (!IsDirectory(scene_dir)) continue;
    const std::string scene = scene_dir.filename().string();
    const fs::path disp0 = scene_dir / "disp_00.npy";
    const fs::path disp1 = scene_dir / "disp_02.npy";
    const bool has_left = IsRegularFile(disp0);
    const bool has_right = IsRegularFile(disp1);
    if (!has_left && !has_right) continue;
    std::vector<int> illuminations;
    if (IsDirectory(scene_dir / "camera_00")) {
      for (const fs::path& file : ListDirectory(scene_dir / "camera_00")) {
        const int k = IlluminationOf(file.filename().string());
        if (k >= 0 &&
            IsRegularFile(scene_dir / "camera_02" / file.filename())) {
          illuminations.push_back(k);
        }
      }
    }
    std::sort(illuminations.begin(), illuminations.end());
    const fs::path calib = scene_dir / "calib_00-02.xml";
    const fs::path mask = scene_dir / "mask_00.png";
    for (const int k : illuminations) {
      const std::string image = "im" + std::to_string(k) + ".png";
      const fs::path left_image = scene_dir / "camera_00" / image;
      const fs::path right_image = scene_dir / "camera_02" / image;
      const std::string stem = "booster_" + scene + "_" + std::to_string(k);
      auto add = [&](StereoReference reference) {
        const bool left = reference == StereoReference::kLeft;
        BoosterEntry entry;
        entry.reference = reference;
        entry.scene = scene;
        entry.illumination = k;
        entry.image0 = left ? left_image : right_image;
        entry.image1 = left ? right_image : left_image;
        entry.disparity = left ? disp0 : disp1;
        entry.calib = calib;
        // mask_00.png belongs to the left view.
        if (left && IsRegularFile(mask)) entry.mask = mask;
        entry.planned.key = MakeSampleKey(stem + (left ? "_l2r" : "_r2l"));
        if (left ? has_right : has_left) {
          entry.reverse_key = MakeSampleKey(stem + (left ? "_r2l" : "_l2r"));
        }
        entry.planned.dataset = std::string(kDataset);
        entry.planned.task = TaskKind::kStereo;
        entry.planned.source_paths = {
            RelativeToRoot(options.root, entry.image0),
            RelativeToRoot(options.root, entry.image1),
            RelativeToRoot(options.root, entry.disparity),
            RelativeToRoot(options.root, entry.calib)};
        if (!entry.mask.empty()) {
          entry.planned.source_paths.push_back(
              RelativeToRoot(options.root, entry.mask));
        }
        // Two ~20 MB 12-Mpx PNGs + float32 flow + mask of 4112x3008.
        entry.planned.estimated_bytes = 40000000 + 4112ull * 3008 * 9;
        entries.push_back(std::move(entry));
      };
      if (want_left && has_left) add(StereoReference::kLeft);
      if (want_right && has_right) add(StereoReference::kRight);
    }
  }
  if (entries.empty()) {
    throw FileError(balanced,
                    "holds no <scene> with camera_00/im<k>.png, "
                    "camera_02/im<k>.png and disp_00.npy (or disp_02.npy for "
                    "--camera right)");
  }
  ApplyLimit(entries, options.limit);
  nlohmann::json byte_options = {
      {"tasks", {"stereo"}},
      {"split", "train"},
      {"setting", "balanced"},
      {"camera", options.camera.empty() ? "left,right" : options.camera},
      {"limit", options.limit},
  };
  return std::make_unique<BoosterSource>(std::move(entries),
                                         std::move(byte_options));
}

// ---------------------------------------------------------------------------
// Synth.

void CreateFolder(const fs::path& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) throw FileError(dir, "cannot create folder: " + error.message());
}

// float32 disparity of one view where the ray hits (occluded and out of view
// included), 0 = no ground truth elsewhere.
cv::Mat BoosterDisparity(const StereoResult& stereo,
                         StereoReference reference) {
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
        const double d = sign * flow.at<cv::Vec2d>(y, x)[0];
        if (d > 0.0) disparity.at<float>(y, x) = static_cast<float>(d);
      }
    }
  }
  return disparity;
}

void SynthBooster(const SynthOptions& options) {
  if (options.out.empty()) {
    throw std::invalid_argument("synth booster: --out is required");
  }
  if (options.sequences < 1 || options.frames < 1 || options.frames > 100) {
    throw std::invalid_argument(
        "synth booster needs sequences >= 1 and 1..100 frames (scenes x "
        "illuminations: frames - 1 scenes of 2 illuminations, at least 1)");
  }
  // Scenes = sequences * max(1, frames - 1), each with two illuminations (the
  // real scenes have several lighting conditions of one static view).
  const int scenes = options.sequences * std::max(1, options.frames - 1);
  StereoRig rig;
  rig.camera.width = 64;
  rig.camera.height = 48;
  rig.camera.fx = rig.camera.fy = 60.0;
  rig.camera.cx = 31.5;
  rig.camera.cy = 23.5;
  rig.baseline = 0.08;
  const Scene scene = MakeSynthScene(options.seed);
  SynthFrames frames_written(options, static_cast<uint64_t>(scenes));
  for (int i = 0; i < scenes; ++i) {
    const fs::path dir =
        options.out / "train" / "balanced" / ("Synth" + std::to_string(i));
    CreateFolder(dir / "camera_00");
    CreateFolder(dir / "camera_02");
    rig.left_from_world = SynthTrajectory(options.seed, i, 1)[0];
    const cv::Mat left = Render(scene, rig.Left()).image;
    const cv::Mat right = Render(scene, rig.Right()).image;
    for (int k = 0; k < 2; ++k) {
      // Illumination k: the same view under a dimmer light.
      const double gain = k == 0 ? 1.0 : 0.6;
      cv::Mat l, r;
      left.convertTo(l, -1, gain);
      right.convertTo(r, -1, gain);
      const std::string name = "im" + std::to_string(k) + ".png";
      WritePng(dir / "camera_00" / name, l);
      WritePng(dir / "camera_02" / name, r);
    }
    const StereoResult left_gt =
        StereoDisparity(scene, rig, StereoReference::kLeft);
    const StereoResult right_gt =
        StereoDisparity(scene, rig, StereoReference::kRight);
    WriteNpy(dir / "disp_00.npy",
             ArrayFromMat(BoosterDisparity(left_gt, StereoReference::kLeft)));
    WriteNpy(dir / "disp_02.npy",
             ArrayFromMat(BoosterDisparity(right_gt, StereoReference::kRight)));
    // mask_00.png: 255 where the left pixel is visible in the right view, 0
    // where occluded (the authors' loaders read 0 as occluded).
    WritePng(dir / "mask_00.png", left_gt.valid);
    cv::FileStorage storage(
        (dir / "calib_00-02.xml").string(),
        cv::FileStorage::WRITE | cv::FileStorage::FORMAT_XML);
    cv::Mat proj_left = cv::Mat::zeros(3, 4, CV_64F);
    proj_left.at<double>(0, 0) = rig.camera.fx;
    proj_left.at<double>(1, 1) = rig.camera.fy;
    proj_left.at<double>(0, 2) = rig.camera.cx;
    proj_left.at<double>(1, 2) = rig.camera.cy;
    proj_left.at<double>(2, 2) = 1.0;
    cv::Mat proj_right = proj_left.clone();
    // cv::stereoRectify's P2: [K | (-f B, 0, 0)], B in the calibration unit.
    proj_right.at<double>(0, 3) = -rig.camera.fx * rig.baseline * 1000.0;
    storage << "proj_matL" << proj_left;
    storage << "proj_matR" << proj_right;
    storage << "baselineLR" << rig.baseline * 1000.0;
    storage.release();
    frames_written.Written();
  }
}

}  // namespace

const DatasetReader& BoosterReader() {
  static const DatasetReader reader{&OpenBooster,
                                    &SynthBooster,
                                    Splits(),
                                    {},
                                    Cameras(),
                                    "docs/datasets/booster.md",
                                    {TaskKind::kStereo}};
  return reader;
}

}  // namespace panconvert
