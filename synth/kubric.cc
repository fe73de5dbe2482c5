#include "synth/kubric.h"

#include "core/pose.h"
#include "formats/binary_io.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <string>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

// The file names of frame f (kubric/file_io.py: five digits).
std::string Frame(int f) {
  char buffer[16];
  std::snprintf(buffer, sizeof(buffer), "%05d", f);
  return buffer;
}

fs::path RgbaPath(const fs::path& dir, int f) {
  return dir / ("rgba_" + Frame(f) + ".png");
}
fs::path DepthPath(const fs::path& dir, int f) {
  return dir / ("depth_" + Frame(f) + ".tiff");
}

constexpr int kSynthSize = 512;         // MOVi full resolution
constexpr double kSynthFocalMm = 35.0;  // movi_def_worker.py camera
constexpr double kSynthSensorMm = 32.0;

// A pose as Kubric stores it (float32 position and w, x, y, z quaternion of
// the Blender c2w), and the exact pose those stored values describe, so that
// the rendering uses what the files say.
struct StoredPose {
  float position[3];
  float quaternion[4];
  Rigid3d cam_from_world;
};

StoredPose StorePose(const Rigid3d& cam_from_world) {
  const Rigid3d world_from_cv = cam_from_world.Inverse();
  // X_cv = S X_gl, so world_from_gl = world_from_cv * S (S = S^-1).
  const Matrix3d world_from_gl =
      world_from_cv.rotation * OpenCVFromCameraAxes(CameraAxes::kOpenGL);
  Eigen::Quaterniond q(world_from_gl);
  if (q.w() < 0) q.coeffs() *= -1.0;
  StoredPose stored;
  const double values[4] = {q.w(), q.x(), q.y(), q.z()};
  for (int k = 0; k < 4; ++k)
    stored.quaternion[k] = static_cast<float>(values[k]);
  for (int k = 0; k < 3; ++k) {
    stored.position[k] = static_cast<float>(world_from_cv.translation[k]);
  }
  Rigid3d world_from_blender;
  world_from_blender.rotation =
      QuaternionFromCoefficients(Vector4d(stored.quaternion[0],
                                          stored.quaternion[1],
                                          stored.quaternion[2],
                                          stored.quaternion[3]),
                                 QuaternionOrder::kWXYZ)
          .toRotationMatrix();
  world_from_blender.translation =
      Vector3d(stored.position[0], stored.position[1], stored.position[2]);
  stored.cam_from_world = CamFromWorldFromNative(
      world_from_blender, PoseDirection::kWorldFromCam, CameraAxes::kOpenGL);
  return stored;
}

// Kubric's (delta_row, delta_col) flow of a correspondence, float32 as
// Blender gives it: the geometric flow wherever the point lies in front of
// camera 1 (the vector pass is dense: occluded and out-of-view pixels
// included), 0 where there is no surface. `sign` -1 gives backward_flow.
cv::Mat KubricFlow(const CorrespondenceResult& match,
                   double sign,
                   double row_scale,
                   double col_scale) {
  cv::Mat out(match.flow.size(), CV_32FC2, cv::Scalar(0, 0));
  for (int y = 0; y < out.rows; ++y) {
    for (int x = 0; x < out.cols; ++x) {
      const auto status =
          static_cast<CorrespondenceStatus>(match.status.at<uint8_t>(y, x));
      if (status == CorrespondenceStatus::kNoDepth ||
          status == CorrespondenceStatus::kBehindTarget) {
        continue;
      }
      const cv::Vec2d f = match.flow.at<cv::Vec2d>(y, x);
      out.at<cv::Vec2f>(y, x) =
          cv::Vec2f(static_cast<float>(sign * f[1] * row_scale),
                    static_cast<float>(sign * f[0] * col_scale));
    }
  }
  return out;
}

// kubric/file_io.py write_flow_batch: one (min, max) over the whole video,
// stored = uint16((flow - min) * 65535 / (max - min)) in float32 as numpy
// computes it (astype truncates), R = delta_row, G = delta_col, B = 0.
void WriteFlowBatch(const fs::path& dir,
                    const std::string& name,
                    const std::vector<cv::Mat>& flows,
                    json& ranges) {
  float lo = std::numeric_limits<float>::infinity();
  float hi = -std::numeric_limits<float>::infinity();
  for (const cv::Mat& flow : flows) {
    double mn = 0.0, mx = 0.0;
    cv::minMaxLoc(flow.reshape(1), &mn, &mx);
    lo = std::min(lo, static_cast<float>(mn));
    hi = std::max(hi, static_cast<float>(mx));
  }
  const float span = hi - lo;
  for (size_t f = 0; f < flows.size(); ++f) {
    cv::Mat image(flows[f].size(), CV_16UC3);
    for (int y = 0; y < image.rows; ++y) {
      const cv::Vec2f* src = flows[f].ptr<cv::Vec2f>(y);
      cv::Vec3w* dst = image.ptr<cv::Vec3w>(y);
      for (int x = 0; x < image.cols; ++x) {
        uint16_t raw[2];
        for (int c = 0; c < 2; ++c) {
          const float v =
              span > 0.0f ? (src[x][c] - lo) * 65535.0f / span : 0.0f;
          raw[c] = static_cast<uint16_t>(std::clamp(v, 0.0f, 65535.0f));
        }
        dst[x] = cv::Vec3w(0, raw[1], raw[0]);  // BGR: B = 0, G, R
      }
    }
    WriteFileBytes(dir / (name + "_" + Frame(static_cast<int>(f)) + ".png"),
                   EncodePng(image));
  }
  ranges[name] = {{"min", static_cast<double>(lo)},
                  {"max", static_cast<double>(hi)}};
}

// rgba_f.png and depth_f.tiff of one rendered frame: the distance to the
// camera centre, Blender's background z of 1e10 scaled to a distance as
// z_to_depth does.
void WriteFrameImages(const fs::path& dir,
                      int f,
                      const PinholeCamera& pinhole,
                      const RenderResult& render) {
  cv::Mat rgba;
  cv::cvtColor(render.image, rgba, cv::COLOR_BGR2BGRA);
  WriteFileBytes(RgbaPath(dir, f), EncodePng(rgba));
  cv::Mat distance = render.distance.clone();
  for (int y = 0; y < distance.rows; ++y) {
    float* d = distance.ptr<float>(y);
    for (int x = 0; x < distance.cols; ++x) {
      if (std::isfinite(d[x])) continue;
      const Vector3d ray = PixelToRay(pinhole, Vector2d(x, y));
      d[x] = static_cast<float>(1e10 * ray.norm() / ray.z());
    }
  }
  std::vector<uchar> tiff;
  cv::imencode(".tiff", distance, tiff, {cv::IMWRITE_TIFF_COMPRESSION, 1});
  WriteFileBytes(DepthPath(dir, f), ByteSpan(tiff.data(), tiff.size()));
}

// metadata.json of a video: flags, metadata and the camera with its
// per-frame positions and quaternions (`poses` from frame -1 on).
json VideoMetadata(const SynthOptions& options,
                   bool normalized,
                   const std::vector<StoredPose>& poses) {
  json positions = json::array(), quaternions = json::array();
  for (int f = 0; f < options.frames; ++f) {
    const StoredPose& pose = poses[f + 1];
    positions.push_back({pose.position[0], pose.position[1], pose.position[2]});
    quaternions.push_back({pose.quaternion[0],
                           pose.quaternion[1],
                           pose.quaternion[2],
                           pose.quaternion[3]});
  }
  const double f_over_w = kSynthFocalMm / kSynthSensorMm;
  const Rigid3d last = poses[options.frames].cam_from_world.Inverse();
  const Matrix3d last_gl =
      last.rotation * OpenCVFromCameraAxes(CameraAxes::kOpenGL);
  json world = json::array();
  for (int r = 0; r < 4; ++r) {
    json row = json::array();
    for (int c = 0; c < 4; ++c) {
      row.push_back(r < 3 ? (c < 3 ? last_gl(r, c) : last.translation[r])
                          : (c < 3 ? 0.0 : 1.0));
    }
    world.push_back(row);
  }
  return json{
      {"flags",
       {{"frame_start", 1},
        {"frame_end", options.frames},
        {"resolution", kSynthSize},
        {"seed", options.seed}}},
      {"metadata",
       {{"resolution", {kSynthSize, kSynthSize}},
        {"frame_rate", 12},
        {"num_frames", options.frames},
        {"flow_unit_note",
         normalized ? "synthetic: normalised flow (Kubric 2021-09..2022-02)"
                    : "synthetic: pixel flow"}}},
      {"camera",
       {{"focal_length", kSynthFocalMm},
        {"sensor_width", kSynthSensorMm},
        {"field_of_view", 2.0 * std::atan2(kSynthSensorMm / 2, kSynthFocalMm)},
        {"positions", positions},
        {"quaternions", quaternions},
        {"K",
         {{f_over_w, 0.0, -0.5}, {0.0, -f_over_w, -0.5}, {0.0, 0.0, -1.0}}},
        {"R", world}}},
      {"instances", json::array()},
  };
}

// One video folder: frames, flows, data_ranges.json, metadata.json and
// events.json. Odd videos use the normalised flow unit of 2021-09 ..
// 2022-02 renders.
void WriteVideo(const SynthOptions& options,
                const Scene& scene,
                const PinholeCamera& pinhole,
                int s,
                SynthFrames& frames_written) {
  // Camera steps of 0.15 and 1.5 degrees: flows of tens of pixels (MOVi-F's
  // moving camera), and posed pairs inside the covisibility range.
  SynthTrajectoryOptions motion;
  motion.step = 0.15;
  motion.turn_degrees = 1.5;
  const bool normalized = s % 2 == 1;
  const fs::path dir = options.out / ("video_" + Frame(s).substr(1));
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) throw FileError(dir, "cannot create folder: " + error.message());
  // The worker moves the camera one frame beyond both ends so the first
  // backward and last forward flows are defined: poses[0] is frame -1.
  const std::vector<Rigid3d> trajectory =
      SynthTrajectory(options.seed, s, options.frames + 2, motion);
  std::vector<StoredPose> poses;
  std::vector<RayCastCamera> cameras;
  for (const Rigid3d& pose : trajectory) {
    poses.push_back(StorePose(pose));
    cameras.emplace_back(pinhole, poses.back().cam_from_world);
  }
  const double scale = normalized ? 1.0 / kSynthSize : 1.0;
  std::vector<cv::Mat> forward, backward;
  for (int f = 0; f < options.frames; ++f) {
    const RayCastCamera& camera = cameras[f + 1];
    WriteFrameImages(dir, f, pinhole, Render(scene, camera));
    forward.push_back(KubricFlow(
        Correspondence(scene, camera, cameras[f + 2]), 1.0, scale, scale));
    backward.push_back(KubricFlow(
        Correspondence(scene, camera, cameras[f]), -1.0, scale, scale));
    frames_written.Written();
  }
  json ranges = json::object();
  WriteFlowBatch(dir, "forward_flow", forward, ranges);
  WriteFlowBatch(dir, "backward_flow", backward, ranges);
  WriteFileBytes(dir / "data_ranges.json", AsBytes(ranges.dump(2)));
  WriteFileBytes(dir / "metadata.json",
                 AsBytes(VideoMetadata(options, normalized, poses).dump(2)));
  WriteFileBytes(dir / "events.json",
                 AsBytes(json{{"collisions", json::array()}}.dump(2)));
}

}  // namespace

void SynthKubric(const SynthOptions& options) {
  const Scene scene = MakeSynthScene(options.seed);
  const double centre = (kSynthSize - 1) / 2.0;
  const PinholeCamera pinhole =
      SynthPinhole(kSynthSize,
                   kSynthSize,
                   kSynthFocalMm / kSynthSensorMm * kSynthSize,
                   centre,
                   centre);
  SynthFrames frames_written = SynthSequenceFrames(options);
  for (int s = 0; s < options.sequences; ++s) {
    WriteVideo(options, scene, pinhole, s, frames_written);
  }
}

}  // namespace panconvert
