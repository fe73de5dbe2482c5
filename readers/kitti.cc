#include "readers/kitti.h"

#include "core/disparity.h"
#include "formats/camera_text.h"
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
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// What differs between the two benchmarks: folder names and the synth camera.
struct KittiLayout {
  std::string_view dataset;
  std::string_view left_folder;   // left colour camera
  std::string_view right_folder;  // right colour camera
  std::string_view disp_occ;      // left disparity, every pixel with GT
  std::string_view disp_noc;      // left disparity, non-occluded pixels
  // Calibration that ships with the benchmark (its own archive, unpacked
  // into the same root): training/<calib_folder>/NNNNNN.txt with the
  // rectified projection matrices of the left and right colour cameras.
  std::string_view calib_folder;
  std::string_view left_projection;
  std::string_view right_projection;
  // Synth camera: a typical calibration of the benchmark (calib files of
  // sequence 000000: P2 of KITTI 2015, P0 of KITTI 2012), image size of its
  // first frame, colour-camera baseline about 0.54 m.
  int width = 0;
  int height = 0;
  double focal = 0.0;
  double cx = 0.0;
  double cy = 0.0;
};

constexpr KittiLayout kKitti2015{"kitti2015",
                                 "image_2",
                                 "image_3",
                                 "disp_occ_0",
                                 "disp_noc_0",
                                 "calib_cam_to_cam",
                                 "P_rect_02",
                                 "P_rect_03",
                                 1242,
                                 375,
                                 721.5377,
                                 609.5593,
                                 172.854};
constexpr KittiLayout kKitti2012{"kitti2012",
                                 "colored_0",
                                 "colored_1",
                                 "disp_occ",
                                 "disp_noc",
                                 "calib",
                                 "P2",
                                 "P3",
                                 1241,
                                 376,
                                 707.0912,
                                 601.8873,
                                 183.1104};
constexpr double kSynthBaseline = 0.54;

// Function-local statics: the registry may ask for a reader during static
// initialisation.
const std::vector<std::string_view>& Passes() {
  static const std::vector<std::string_view> passes = {"occ", "noc"};
  return passes;
}
const std::vector<std::string_view>& Splits() {
  static const std::vector<std::string_view> splits = {"training"};
  return splits;
}

constexpr std::string_view kFlowValidRule =
    "KITTI flow PNG B != 0 (flow_occ: every pixel with ground truth, "
    "flow_noc: non-occluded pixels only) and |u|, |v| < flow_bound_px";
constexpr std::string_view kStereoValidRule =
    "KITTI disparity PNG value / 256 > 0 (0 = no ground truth) and < "
    "flow_bound_px "
    "(disp_occ: every pixel with ground truth, disp_noc: non-occluded only)";

// "NNNNNN_10.png" -> "NNNNNN"; "" for any other name (KITTI's GT folders
// hold only the reference frame _10 of each pair).
std::string FrameOfGroundTruth(const std::string& name) {
  constexpr std::string_view kSuffix = "_10.png";
  if (name.size() != 6 + kSuffix.size()) return "";
  if (name.compare(6, kSuffix.size(), kSuffix) != 0) return "";
  for (int i = 0; i < 6; ++i) {
    if (!std::isdigit(static_cast<unsigned char>(name[i]))) return "";
  }
  return name.substr(0, 6);
}

struct KittiEntry {
  PlannedSample planned;
  SourcePath image0, image1, ground_truth;
  SourcePath calib;   // empty when the calibration archive is absent
  std::string frame;  // "000046"
};

// The rectified colour pair of a KITTI calibration file.
struct KittiColourPair {
  KittiRectifiedCamera left, right;
  // Along the rectified x axis: Z = f B / d.
  double baseline = 0.0;
  // cam1_from_cam0 of the left -> right pair: X_right = X_left + (t_right -
  // t_left), both cameras sharing the rectified orientation.
  Rigid3d right_from_left;
};

KittiColourPair ReadColourPair(const KittiLayout& layout,
                               const fs::path& path) {
  const KittiCalib calib = ReadKittiCalib(path);
  KittiColourPair pair;
  pair.left =
      KittiCameraFromProjection(calib, std::string(layout.left_projection));
  pair.right =
      KittiCameraFromProjection(calib, std::string(layout.right_projection));
  pair.baseline = pair.left.t.x() - pair.right.t.x();
  if (!(pair.baseline > 0.0)) {
    throw FileError(path,
                    std::string(layout.right_projection) +
                        " is not to the right of " +
                        std::string(layout.left_projection) + " (baseline " +
                        std::to_string(pair.baseline) + " m)");
  }
  pair.right_from_left.translation = pair.right.t - pair.left.t;
  return pair;
}

class KittiSource : public EntrySampleSource<KittiEntry> {
 public:
  KittiSource(std::vector<KittiEntry> entries,
              nlohmann::json byte_options,
              std::string pass,
              const KittiLayout& layout,
              fs::path root)
      : EntrySampleSource(std::move(entries), std::move(byte_options)),
        pass_(std::move(pass)),
        layout_(layout),
        root_(std::move(root)) {}

 protected:
  Sample ConvertEntry(const KittiEntry& entry) const override {
    const bool stereo = entry.planned.task == TaskKind::kStereo;
    FlowField field;
    if (stereo) {
      // Left disparity: x_right = x_left - d, F = (-d, 0) (DESIGN.md §2).
      const ScalarField disparity = ReadKittiDisparityPng(entry.ground_truth);
      field = DisparityToFlow(disparity.values, StereoReference::kLeft);
    } else {
      field = ReadKittiFlowPng(entry.ground_truth);
    }
    FinalizeFlowField(field);
    SampleImage image0 = ReadSampleImage(entry.image0);
    SampleImage image1 = ReadSampleImage(entry.image1);
    const cv::Size size = field.flow.size();
    CheckSameSize(image0.size, size, entry.planned.key + " img0");
    CheckSameSize(image1.size, size, entry.planned.key + " img1");

    Sample sample = MakeSample(entry.planned,
                               "training",
                               "",
                               std::move(image0),
                               std::move(image1),
                               std::move(field),
                               stereo ? kStereoValidRule : kFlowValidRule);
    sample.meta["role"] = "evaluation";
    sample.meta["pass"] = pass_;
    sample.meta["frame"] = entry.frame;
    sample.meta["camera_model"] = "pinhole";
    if (!entry.calib.empty()) {
      const KittiColourPair pair = ReadColourPair(layout_, entry.calib);
      const Matrix3d& k0 = pair.left.K;
      const Matrix3d& k1 = stereo ? pair.right.K : pair.left.K;
      sample.meta["K0"] =
          CameraMatrixJson(k0(0, 0), k0(1, 1), k0(0, 2), k0(1, 2));
      sample.meta["K1"] =
          CameraMatrixJson(k1(0, 0), k1(1, 1), k1(0, 2), k1(1, 2));
      sample.meta["calib_source"] = RelativeToRoot(root_, entry.calib);
      if (stereo) {
        sample.meta["focal_px"] = k0(0, 0);
        sample.meta["baseline"] = pair.baseline;
        sample.meta["baseline_unit"] = "m";
        sample.meta["T_10"] = PoseMatrixJson(pair.right_from_left);
        sample.meta["pose_unit"] = "m";
      }
    } else {
      sample.meta["calibration"] =
          "absent: training/" + std::string(layout_.calib_folder) + "/" +
          entry.frame + ".txt not found, no K0/K1/baseline";
    }
    if (stereo) {
      sample.meta["camera"] = "left";
      sample.meta["reference"] = "left";
      sample.meta["disparity_source"] = "disparity";
      sample.meta["disparity_encoding"] =
          "uint16 png, value / 256 px, 0 = no ground truth";
      sample.meta["reverse"] =
          "not shipped: KITTI has no right-view disparity, so no r2l sample";
    } else {
      sample.meta["camera"] = "left";
      sample.meta["frames"] = {"10", "11"};
      sample.meta["flow_encoding"] =
          "uint16 rgb png, u = (R - 2^15) / 64, v = (G - 2^15) / 64, B = valid";
    }
    return sample;
  }

 private:
  std::string pass_;
  const KittiLayout& layout_;
  fs::path root_;
};

std::unique_ptr<SampleSource> OpenKitti(const KittiLayout& layout,
                                        const ReaderOptions& options) {
  const std::string dataset(layout.dataset);
  CheckDatasetRoot(options.root, layout.dataset);
  if (options.tasks.count(TaskKind::kPosed) > 0) {
    throw std::invalid_argument(
        dataset +
        " has no posed pairs (the benchmark ships no depth or poses); use "
        "--tasks flow,stereo");
  }
  CheckChoice(layout.dataset, "split", options.split, Splits());
  CheckChoice(layout.dataset, "pass", options.pass, Passes());
  CheckChoice(layout.dataset, "camera", options.camera, {"left"});
  const std::string pass = options.pass.empty() ? "occ" : options.pass;
  const fs::path training = options.root / "training";
  if (!IsDirectory(training)) {
    throw FileError(options.root,
                    "holds no training/ folder (" + dataset +
                        " layout: training/" + std::string(layout.left_folder) +
                        "/NNNNNN_10.png ...)");
  }
  const fs::path left = training / layout.left_folder;
  const fs::path right = training / layout.right_folder;
  const fs::path flow_dir = training / ("flow_" + pass);
  const fs::path disp_dir =
      training / (pass == "occ" ? layout.disp_occ : layout.disp_noc);
  // Explicitly requested tasks need their folders; with every task selected
  // (no --tasks) a folder that was not downloaded is skipped.
  const bool explicit_tasks = !options.tasks.empty();
  auto use = [&](TaskKind task, const fs::path& dir) {
    if (!options.WantsTask(task)) return false;
    if (IsDirectory(dir)) return true;
    if (explicit_tasks) {
      throw FileError(dir,
                      "does not exist (needed for --tasks " +
                          std::string(TaskKindName(task)) + ", --pass " + pass +
                          ")");
    }
    return false;
  };
  const bool want_flow = use(TaskKind::kFlow, flow_dir);
  const bool want_stereo = use(TaskKind::kStereo, disp_dir);
  const fs::path calib_dir = training / layout.calib_folder;

  auto frames_in = [&](const fs::path& dir) {
    std::vector<std::string> frames;
    for (const fs::path& file : ListDirectory(dir, [](const std::string& n) {
           return !FrameOfGroundTruth(n).empty();
         })) {
      frames.push_back(FrameOfGroundTruth(file.filename().string()));
    }
    return frames;
  };
  std::vector<std::string> flow_frames, disp_frames;
  if (want_flow) flow_frames = frames_in(flow_dir);
  if (want_stereo) disp_frames = frames_in(disp_dir);
  std::vector<std::string> frames = flow_frames;
  frames.insert(frames.end(), disp_frames.begin(), disp_frames.end());
  std::sort(frames.begin(), frames.end());
  frames.erase(std::unique(frames.begin(), frames.end()), frames.end());

  std::vector<KittiEntry> entries;
  const std::string stem = dataset + "_" + pass + "_";
  for (const std::string& frame : frames) {
    auto add = [&](TaskKind task,
                   const fs::path& image0,
                   const fs::path& image1,
                   const fs::path& gt,
                   const std::string& key) {
      KittiEntry entry;
      entry.frame = frame;
      entry.image0 = image0;
      entry.image1 = image1;
      entry.ground_truth = gt;
      entry.planned.key = MakeSampleKey(key);
      entry.planned.dataset = dataset;
      entry.planned.task = task;
      entry.planned.source_paths = {RelativeToRoot(options.root, image0),
                                    RelativeToRoot(options.root, image1),
                                    RelativeToRoot(options.root, gt)};
      const fs::path calib = calib_dir / (frame + ".txt");
      if (IsRegularFile(calib)) {
        entry.calib = calib;
        entry.planned.source_paths.push_back(
            RelativeToRoot(options.root, calib));
      }
      // Two ~0.9 MB PNGs + float32 flow + mask of a 1242x375 frame.
      entry.planned.estimated_bytes = 1800000 + 1242ull * 375 * 9;
      entries.push_back(std::move(entry));
    };
    const std::string name10 = frame + "_10.png";
    if (std::binary_search(flow_frames.begin(), flow_frames.end(), frame)) {
      add(TaskKind::kFlow,
          left / name10,
          left / (frame + "_11.png"),
          flow_dir / name10,
          stem + frame + "_10_11");
    }
    if (std::binary_search(disp_frames.begin(), disp_frames.end(), frame)) {
      add(TaskKind::kStereo,
          left / name10,
          right / name10,
          disp_dir / name10,
          stem + frame + "_10_l2r");
    }
  }
  if (entries.empty()) {
    throw FileError(training,
                    "holds no ground truth NNNNNN_10.png in flow_" + pass +
                        "/ or " + disp_dir.filename().string() + "/ (" +
                        dataset + " layout, --pass " + pass + ")");
  }
  ApplyLimit(entries, options.limit);
  nlohmann::json tasks = nlohmann::json::array();
  if (want_flow) tasks.push_back("flow");
  if (want_stereo) tasks.push_back("stereo");
  nlohmann::json byte_options = {
      {"tasks", tasks},
      {"split", "training"},
      {"pass", pass},
      {"limit", options.limit},
  };
  return std::make_unique<KittiSource>(
      std::move(entries), std::move(byte_options), pass, layout, options.root);
}

std::unique_ptr<SampleSource> OpenKitti2012(const ReaderOptions& options) {
  return OpenKitti(kKitti2012, options);
}
std::unique_ptr<SampleSource> OpenKitti2015(const ReaderOptions& options) {
  return OpenKitti(kKitti2015, options);
}

void CreateFolder(const fs::path& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) throw FileError(dir, "cannot create folder: " + error.message());
}

bool IsStatus(const cv::Mat& status, int y, int x, CorrespondenceStatus s) {
  return static_cast<CorrespondenceStatus>(status.at<uint8_t>(y, x)) == s;
}

// KITTI's flow_occ holds every pixel with ground truth, flow_noc only the
// non-occluded ones; here "with ground truth" = the exact correspondence
// lands in img1 (visible or occluded there).
FlowField KittiFlowGroundTruth(const CorrespondenceResult& result,
                               bool with_occluded) {
  FlowField field;
  field.flow = cv::Mat(result.flow.size(), CV_32FC2, cv::Scalar(0, 0));
  field.valid = cv::Mat(result.flow.size(), CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < field.flow.rows; ++y) {
    for (int x = 0; x < field.flow.cols; ++x) {
      const bool ok =
          IsStatus(result.status, y, x, CorrespondenceStatus::kValid) ||
          (with_occluded &&
           IsStatus(result.status, y, x, CorrespondenceStatus::kOccluded));
      if (!ok) continue;
      const cv::Vec2d f = result.flow.at<cv::Vec2d>(y, x);
      field.flow.at<cv::Vec2f>(y, x) =
          cv::Vec2f(static_cast<float>(f[0]), static_cast<float>(f[1]));
      field.valid.at<uint8_t>(y, x) = kValid;
    }
  }
  return field;
}

// round(256 d) of the left disparity, 0 where KITTI has no ground truth.
cv::Mat KittiDisparityGroundTruth(const StereoResult& stereo,
                                  bool with_occluded) {
  const cv::Mat& flow = stereo.correspondence.flow;
  const cv::Mat& status = stereo.correspondence.status;
  cv::Mat raw(flow.size(), CV_16UC1, cv::Scalar(0));
  for (int y = 0; y < flow.rows; ++y) {
    for (int x = 0; x < flow.cols; ++x) {
      const bool ok = IsStatus(status, y, x, CorrespondenceStatus::kValid) ||
                      (with_occluded &&
                       IsStatus(status, y, x, CorrespondenceStatus::kOccluded));
      if (!ok) continue;
      const double code = std::round(-flow.at<cv::Vec2d>(y, x)[0] * 256.0);
      if (code >= 1.0 && code <= 65535.0) {
        raw.at<uint16_t>(y, x) = static_cast<uint16_t>(code);
      }
    }
  }
  return raw;
}

// The synth rig's calibration file: P = K [I | t] for the grey cameras 0/1
// and the colour cameras 2/3, with KITTI-like offsets of the colour cameras
// from the rectified camera-0 frame (t_2 ~ (0.06, 3e-4, 2.7e-3) m) and camera
// 3 exactly the baseline to the right of camera 2, as the rig renders them.
void WriteSynthCalib(const KittiLayout& layout,
                     const PinholeCamera& camera,
                     const fs::path& path) {
  auto projection = [&](const Vector3d& t) {
    const Vector3d p4 = camera.K() * t;
    return std::vector<double>{camera.fx,
                               0.0,
                               camera.cx,
                               p4.x(),
                               0.0,
                               camera.fy,
                               camera.cy,
                               p4.y(),
                               0.0,
                               0.0,
                               1.0,
                               p4.z()};
  };
  const Vector3d t2(0.06, 3e-4, 2.7e-3);
  const Vector3d t3 = t2 - Vector3d(kSynthBaseline, 0.0, 0.0);
  const Vector3d t1(-kSynthBaseline, 0.0, 0.0);
  std::ofstream out(path);
  if (layout.dataset == "kitti2015") {
    out << "calib_time: 09-Jan-2012 13:57:47\n";
    out << "corner_dist: 9.950000e-02\n";
    WriteKittiCalibRow(
        out, "S_rect_02", {double(camera.width), double(camera.height)});
    WriteKittiCalibRow(out, "P_rect_00", projection(Vector3d::Zero()));
    WriteKittiCalibRow(out, "P_rect_01", projection(t1));
    WriteKittiCalibRow(out, "P_rect_02", projection(t2));
    WriteKittiCalibRow(out, "P_rect_03", projection(t3));
  } else {
    WriteKittiCalibRow(out, "P0", projection(Vector3d::Zero()));
    WriteKittiCalibRow(out, "P1", projection(t1));
    WriteKittiCalibRow(out, "P2", projection(t2));
    WriteKittiCalibRow(out, "P3", projection(t3));
  }
  if (!out) throw FileError(path, "cannot write");
}

void SynthKitti(const KittiLayout& layout, const SynthOptions& options) {
  const std::string dataset(layout.dataset);
  if (options.out.empty()) {
    throw std::invalid_argument("synth " + dataset + ": --out is required");
  }
  if (options.sequences < 1 || options.frames < 2) {
    throw std::invalid_argument("synth " + dataset +
                                " needs sequences >= 1 and frames >= 2");
  }
  // KITTI's training split has one frame pair (_10, _11) per sequence number;
  // synth writes (frames - 1) pairs per sequence, each numbered on.
  const int pairs = options.sequences * (options.frames - 1);
  if (pairs > 1000000) {
    throw std::invalid_argument("synth " + dataset + ": too many pairs");
  }
  StereoRig rig;
  rig.camera.width = layout.width;
  rig.camera.height = layout.height;
  rig.camera.fx = rig.camera.fy = layout.focal;
  rig.camera.cx = layout.cx;
  rig.camera.cy = layout.cy;
  rig.baseline = kSynthBaseline;
  const Scene scene = MakeSynthScene(options.seed);
  const fs::path training = options.out / "training";
  const fs::path left_dir = training / layout.left_folder;
  const fs::path right_dir = training / layout.right_folder;
  for (const fs::path& dir : {left_dir,
                              right_dir,
                              training / "flow_occ",
                              training / "flow_noc",
                              training / layout.disp_occ,
                              training / layout.disp_noc,
                              training / layout.calib_folder}) {
    CreateFolder(dir);
  }
  int index = 0;
  SynthFrames frames_written(options, static_cast<uint64_t>(pairs));
  for (int s = 0; s < options.sequences; ++s) {
    const std::vector<Rigid3d> poses =
        SynthTrajectory(options.seed, s, options.frames);
    for (int f = 0; f + 1 < options.frames; ++f, ++index) {
      char frame[16];
      std::snprintf(frame, sizeof(frame), "%06d", index);
      const std::string name10 = std::string(frame) + "_10.png";
      const std::string name11 = std::string(frame) + "_11.png";
      StereoRig rig10 = rig, rig11 = rig;
      rig10.left_from_world = poses[f];
      rig11.left_from_world = poses[f + 1];
      const RayCastCamera left10 = rig10.Left(), left11 = rig11.Left();
      WritePng(left_dir / name10, Render(scene, left10).image);
      WritePng(left_dir / name11, Render(scene, left11).image);
      WritePng(right_dir / name10, Render(scene, rig10.Right()).image);
      WritePng(right_dir / name11, Render(scene, rig11.Right()).image);
      const CorrespondenceResult flow = Correspondence(scene, left10, left11);
      WriteFileBytes(training / "flow_occ" / name10,
                     EncodeKittiFlowPng(KittiFlowGroundTruth(flow, true)));
      WriteFileBytes(training / "flow_noc" / name10,
                     EncodeKittiFlowPng(KittiFlowGroundTruth(flow, false)));
      WriteSynthCalib(
          layout,
          rig.camera,
          training / layout.calib_folder / (std::string(frame) + ".txt"));
      const StereoResult stereo =
          StereoDisparity(scene, rig10, StereoReference::kLeft);
      WritePng(training / layout.disp_occ / name10,
               KittiDisparityGroundTruth(stereo, true));
      WritePng(training / layout.disp_noc / name10,
               KittiDisparityGroundTruth(stereo, false));
      frames_written.Written();
    }
  }
}

void SynthKitti2012(const SynthOptions& options) {
  SynthKitti(kKitti2012, options);
}
void SynthKitti2015(const SynthOptions& options) {
  SynthKitti(kKitti2015, options);
}

}  // namespace

const DatasetReader& Kitti2012Reader() {
  static const DatasetReader reader{&OpenKitti2012,
                                    &SynthKitti2012,
                                    Splits(),
                                    Passes(),
                                    {"left"},
                                    "docs/datasets/kitti.md",
                                    {TaskKind::kFlow, TaskKind::kStereo}};
  return reader;
}

const DatasetReader& Kitti2015Reader() {
  static const DatasetReader reader{&OpenKitti2015,
                                    &SynthKitti2015,
                                    Splits(),
                                    Passes(),
                                    {"left"},
                                    "docs/datasets/kitti.md",
                                    {TaskKind::kFlow, TaskKind::kStereo}};
  return reader;
}

}  // namespace panconvert
