#include "synth/synth_scene.h"

#include "core/check.h"
#include "core/random.h"
#include "formats/camera_text.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/pfm.h"

#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <fstream>
#include <limits>
#include <string>

namespace panconvert {

Scene MakeSynthScene(uint64_t /*seed*/) { return MakeDemoScene(); }

std::vector<Rigid3d> SynthTrajectory(uint64_t seed,
                                     int sequence,
                                     int frames,
                                     const SynthTrajectoryOptions& options) {
  PANCONVERT_CHECK_MSG(frames >= 1, "SynthTrajectory: frames must be >= 1");
  SplitMix64 random = SplitMix64::FromSeedAndKey(
      seed, "synth_trajectory_" + std::to_string(sequence));
  auto symmetric = [&random] { return 2.0 * random.UniformDouble() - 1.0; };
  const Vector3d target(0.0, 0.0, 2.0);
  const Vector3d base_eye(0.0, -3.0, -1.5);
  // Sequences start a little apart (up to 0.15 units).
  const Vector3d start =
      target + options.distance_scale * (base_eye - target) +
      0.15 * Vector3d(symmetric(), 0.5 * symmetric(), 0.5 * symmetric());
  Vector3d direction(symmetric(), 0.3 * symmetric(), 0.5 * symmetric());
  if (direction.norm() < 1e-3) direction = Vector3d::UnitX();
  direction.normalize();
  const double pi = std::acos(-1.0);
  const double turn = options.turn_degrees * pi / 180.0;
  std::vector<Rigid3d> poses;
  poses.reserve(frames);
  for (int f = 0; f < frames; ++f) {
    const Vector3d eye = start + (options.step * f) * direction;
    // The gaze swings sideways and up/down a little, frame by frame.
    const Vector3d look =
        target +
        Vector3d(std::sin(turn * f) * 2.0, std::sin(0.5 * turn * f), 0.0);
    poses.push_back(LookAt(eye, look));
  }
  return poses;
}

Bytes EncodeJpeg(const cv::Mat& image, int quality) {
  PANCONVERT_CHECK_MSG(image.type() == CV_8UC3 || image.type() == CV_8UC1,
                       "EncodeJpeg: image must be CV_8UC3 or CV_8UC1");
  std::vector<uchar> buffer;
  const std::vector<int> params = {
      cv::IMWRITE_JPEG_QUALITY, quality, cv::IMWRITE_JPEG_OPTIMIZE, 0};
  PANCONVERT_CHECK_MSG(cv::imencode(".jpg", image, buffer, params),
                       "EncodeJpeg: OpenCV failed to encode");
  return Bytes(buffer.begin(), buffer.end());
}

void WriteMiddleburyStyleGroundTruth(const StereoResult& stereo,
                                     StereoReference reference,
                                     const std::filesystem::path& pfm,
                                     const std::filesystem::path& mask_png) {
  const cv::Mat& flow = stereo.correspondence.flow;
  const cv::Mat& status = stereo.correspondence.status;
  cv::Mat disparity(flow.size(),
                    CV_32FC1,
                    cv::Scalar(std::numeric_limits<float>::infinity()));
  cv::Mat mask(flow.size(), CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < flow.rows; ++y) {
    for (int x = 0; x < flow.cols; ++x) {
      const auto s =
          static_cast<CorrespondenceStatus>(status.at<uint8_t>(y, x));
      if (s != CorrespondenceStatus::kValid &&
          s != CorrespondenceStatus::kOccluded &&
          s != CorrespondenceStatus::kOutOfView) {
        continue;
      }
      const double u = flow.at<cv::Vec2d>(y, x)[0];
      disparity.at<float>(y, x) =
          static_cast<float>(reference == StereoReference::kLeft ? -u : u);
      mask.at<uint8_t>(y, x) = s == CorrespondenceStatus::kValid ? 255 : 128;
    }
  }
  WritePfm(pfm, disparity);
  WritePng(mask_png, mask);
}

void WriteSynthMiddleburyCalib(const std::filesystem::path& path,
                               const StereoRig& rig,
                               int ndisp) {
  MiddleburyCalib calib;
  calib.cam0 = rig.camera.K();
  calib.cam1 = rig.camera.K();
  calib.doffs = 0.0;
  calib.baseline = rig.baseline * 1000.0;
  calib.width = rig.camera.width;
  calib.height = rig.camera.height;
  calib.ndisp = ndisp;
  std::ofstream out(path);
  WriteMiddleburyCalib(out, calib);
  if (!out) throw FileError(path, "cannot write");
}

cv::Mat HitDisparity(const StereoResult& stereo,
                     StereoReference reference,
                     double scale) {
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
            static_cast<float>(sign * flow.at<cv::Vec2d>(y, x)[0] * scale);
      }
    }
  }
  return disparity;
}

cv::Mat QuantisedDisparityCodes(
    const StereoResult& stereo,
    StereoReference reference,
    double scale,
    const std::function<bool(CorrespondenceStatus)>& keep) {
  const cv::Mat& flow = stereo.correspondence.flow;
  const cv::Mat& status = stereo.correspondence.status;
  cv::Mat raw(flow.size(), CV_16UC1, cv::Scalar(0));
  for (int y = 0; y < flow.rows; ++y) {
    for (int x = 0; x < flow.cols; ++x) {
      if (!keep(static_cast<CorrespondenceStatus>(status.at<uint8_t>(y, x)))) {
        continue;
      }
      const double u = flow.at<cv::Vec2d>(y, x)[0];
      const double d = reference == StereoReference::kLeft ? -u : u;
      const double code = std::round(d * scale);
      if (code >= 1.0 && code <= 65535.0) {
        raw.at<uint16_t>(y, x) = static_cast<uint16_t>(code);
      }
    }
  }
  return raw;
}

SynthFrames SynthSequenceFrames(const SynthOptions& options) {
  return SynthFrames(options,
                     static_cast<uint64_t>(options.sequences) *
                         static_cast<uint64_t>(options.frames));
}

StereoRig SynthStereoRig(const PinholeCamera& camera,
                         const Rigid3d& left_from_world,
                         double baseline) {
  StereoRig rig;
  rig.camera = camera;
  rig.left_from_world = left_from_world;
  rig.baseline = baseline;
  return rig;
}

}  // namespace panconvert
