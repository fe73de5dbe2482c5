#include "synth/kitti.h"

#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/png16.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// The folders of each benchmark and its camera: a typical calibration
// (calib files of sequence 000000: P2 of KITTI 2015, P0 of KITTI 2012), the
// image size of its first frame, a colour-camera baseline of about 0.54 m.
struct KittiSynthLayout {
  std::string_view dataset;
  std::string_view left_folder;   // left colour camera
  std::string_view right_folder;  // right colour camera
  std::string_view disp_occ;      // left disparity, every pixel with GT
  std::string_view disp_noc;      // left disparity, non-occluded pixels
  std::string_view calib_folder;  // training/<calib_folder>/NNNNNN.txt
  int width = 0;
  int height = 0;
  double focal = 0.0;
  double cx = 0.0;
  double cy = 0.0;
};

constexpr KittiSynthLayout kKitti2015{"kitti2015",
                                      "image_2",
                                      "image_3",
                                      "disp_occ_0",
                                      "disp_noc_0",
                                      "calib_cam_to_cam",
                                      1242,
                                      375,
                                      721.5377,
                                      609.5593,
                                      172.854};
constexpr KittiSynthLayout kKitti2012{"kitti2012",
                                      "colored_0",
                                      "colored_1",
                                      "disp_occ",
                                      "disp_noc",
                                      "calib",
                                      1241,
                                      376,
                                      707.0912,
                                      601.8873,
                                      183.1104};
constexpr double kSynthBaseline = 0.54;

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
  return QuantisedDisparityCodes(
      stereo, StereoReference::kLeft, 256.0, [&](CorrespondenceStatus s) {
        return s == CorrespondenceStatus::kValid ||
               (with_occluded && s == CorrespondenceStatus::kOccluded);
      });
}

// The synth rig's calibration file: P = K [I | t] for the grey cameras 0/1
// and the colour cameras 2/3, with KITTI-like offsets of the colour cameras
// from the rectified camera-0 frame (t_2 ~ (0.06, 3e-4, 2.7e-3) m) and camera
// 3 exactly the baseline to the right of camera 2, as the rig renders them.
void WriteSynthCalib(const KittiSynthLayout& layout,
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

void SynthKitti(const KittiSynthLayout& layout, const SynthOptions& options) {
  const std::string dataset(layout.dataset);
  if (options.frames < 2) {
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

}  // namespace

void SynthKitti2012(const SynthOptions& options) {
  SynthKitti(kKitti2012, options);
}
void SynthKitti2015(const SynthOptions& options) {
  SynthKitti(kKitti2015, options);
}

}  // namespace panconvert
