#include "synth/kubric.h"

#include "core/pose.h"
#include "formats/binary_io.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/tf_example.h"
#include "formats/tfrecord.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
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

// ---- The TFDS form (WriteKubricTfds).

namespace tfds {

// numpy's np.round: halves to even (the default rounding mode).
double RoundHalfEven(double v) { return std::nearbyint(v); }

// kubric subsample_nearest_neighbor: sample floor((step - 1) / 2) of each
// step x step block.
cv::Mat SubsampleNearest(const cv::Mat& image, int step) {
  if (step == 1) return image;
  const int offset = (step - 1) / 2;
  cv::Mat out(image.rows / step, image.cols / step, image.type());
  const size_t pixel = image.elemSize();
  for (int y = 0; y < out.rows; ++y) {
    for (int x = 0; x < out.cols; ++x) {
      std::memcpy(out.ptr(y, x),
                  image.ptr(y * step + offset, x * step + offset),
                  pixel);
    }
  }
  return out;
}

// kubric subsample_avg of the RGB channels: block mean, np.round, uint8
// (BGR in, BGR out).
cv::Mat SubsampleAverage(const cv::Mat& bgra, int step) {
  cv::Mat out(bgra.rows / step, bgra.cols / step, CV_8UC3);
  for (int y = 0; y < out.rows; ++y) {
    for (int x = 0; x < out.cols; ++x) {
      for (int c = 0; c < 3; ++c) {
        double sum = 0.0;
        for (int dy = 0; dy < step; ++dy) {
          for (int dx = 0; dx < step; ++dx) {
            sum += bgra.at<cv::Vec4b>(y * step + dy, x * step + dx)[c];
          }
        }
        out.at<cv::Vec3b>(y, x)[c] =
            static_cast<uint8_t>(RoundHalfEven(sum / (step * step)));
      }
    }
  }
  return out;
}

cv::Mat ReadUnchanged(const fs::path& path) {
  cv::Mat image = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (image.empty()) throw FileError(path, "cannot be read back");
  return image;
}

json ReadJson(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  return json::parse(bytes.begin(), bytes.end());
}

// forward_flow / backward_flow codes (R = delta_row, G = delta_col of the
// raw PNGs) of every frame, subsampled, as one int64 list.
std::vector<int64_t> FlowCodes(const fs::path& video,
                               const std::string& name,
                               int frames,
                               int step) {
  std::vector<int64_t> codes;
  for (int f = 0; f < frames; ++f) {
    const cv::Mat png = SubsampleNearest(
        ReadUnchanged(video / (name + "_" + Frame(f) + ".png")), step);
    for (int y = 0; y < png.rows; ++y) {
      for (int x = 0; x < png.cols; ++x) {
        const cv::Vec3w bgr = png.at<cv::Vec3w>(y, x);
        codes.push_back(bgr[2]);
        codes.push_back(bgr[1]);
      }
    }
  }
  return codes;
}

// depth: subsampled float32 distances re-quantised over the video's range
// (convert_float_to_uint16 in float32 as numpy computes it).
void AddDepth(const fs::path& video,
              int frames,
              int step,
              TfExampleWriter& example) {
  std::vector<cv::Mat> depth;
  float lo = std::numeric_limits<float>::infinity();
  float hi = -lo;
  for (int f = 0; f < frames; ++f) {
    depth.push_back(SubsampleNearest(ReadUnchanged(DepthPath(video, f)), step));
    double mn = 0.0, mx = 0.0;
    cv::minMaxLoc(depth.back(), &mn, &mx);
    lo = std::min(lo, static_cast<float>(mn));
    hi = std::max(hi, static_cast<float>(mx));
  }
  for (const cv::Mat& d : depth) {
    cv::Mat codes(d.size(), CV_16UC1);
    for (int y = 0; y < d.rows; ++y) {
      for (int x = 0; x < d.cols; ++x) {
        const float v = (d.at<float>(y, x) - lo) / (hi - lo) * 65535.0f;
        codes.at<uint16_t>(y, x) = static_cast<uint16_t>(RoundHalfEven(v));
      }
    }
    example.bytes["depth"].push_back(EncodePng(codes));
  }
  example.floats["metadata/depth_range"] = {lo, hi};
}

std::vector<float> FloatList(const json& rows) {
  std::vector<float> out;
  for (const json& row : rows) {
    for (const json& v : row) out.push_back(v.get<float>());
  }
  return out;
}

// One video's record, as load_scene_directory and the TFDS encoders make
// it.
Bytes VideoRecord(const fs::path& video, int size) {
  const json metadata = ReadJson(video / "metadata.json");
  const json ranges = ReadJson(video / "data_ranges.json");
  const int frames = metadata["metadata"]["num_frames"].get<int>();
  const int rendered = metadata["metadata"]["resolution"][0].get<int>();
  const int step = rendered / size;
  const bool normalized =
      metadata["metadata"]["flow_unit_note"].get<std::string>().find(
          "normalised") != std::string::npos;
  TfExampleWriter example;
  const std::string name = video.filename().string();
  example.bytes["metadata/video_name"] = {Bytes(name.begin(), name.end())};
  example.int64s["metadata/width"] = {size};
  example.int64s["metadata/height"] = {size};
  example.int64s["metadata/num_frames"] = {frames};
  example.int64s["metadata/num_instances"] = {0};
  for (int f = 0; f < frames; ++f) {
    example.bytes["video"].push_back(
        EncodePng(SubsampleAverage(ReadUnchanged(RgbaPath(video, f)), step)));
  }
  for (const std::string name : {"forward_flow", "backward_flow"}) {
    const double factor = normalized ? 512.0 / step : 1.0 / step;
    example.floats["metadata/" + name + "_range"] = {
        static_cast<float>(ranges[name]["min"].get<double>() * factor),
        static_cast<float>(ranges[name]["max"].get<double>() * factor)};
    example.int64s[name] = FlowCodes(video, name, frames, step);
  }
  AddDepth(video, frames, step, example);
  const json& camera = metadata["camera"];
  for (const char* key : {"focal_length", "sensor_width", "field_of_view"}) {
    example.floats[std::string("camera/") + key] = {camera[key].get<float>()};
  }
  example.floats["camera/positions"] = FloatList(camera["positions"]);
  example.floats["camera/quaternions"] = FloatList(camera["quaternions"]);
  return example.Encode();
}

json Shape(std::initializer_list<int> dims) {
  json out = json::array();
  for (const int d : dims) out.push_back(std::to_string(d));
  return {{"dimensions", out}};
}

json Feature(const std::string& module, const std::string& cls, json body) {
  const std::string key = body.begin().key();
  return {{"pythonClassName",
           "tensorflow_datasets.core.features." + module + "." + cls},
          {key, body.begin().value()}};
}

json TensorFeature(std::initializer_list<int> shape, const std::string& dtype) {
  return Feature(
      "tensor_feature",
      "Tensor",
      {{"tensor",
        {{"shape", Shape(shape)}, {"dtype", dtype}, {"encoding", "none"}}}});
}

json SequenceFeature(json inner, int length) {
  return Feature(
      "sequence_feature",
      "Sequence",
      {{"sequence",
        {{"feature", std::move(inner)}, {"length", std::to_string(length)}}}});
}

json DictFeature(json features) {
  return Feature("features_dict",
                 "FeaturesDict",
                 {{"featuresDict", {{"features", std::move(features)}}}});
}

// features.json of the fields written (a subset of movi_f.py's), in the
// proto-JSON layout of current TFDS.
json FeaturesJson(int frames, int size) {
  const json text = Feature("text_feature", "Text", {{"text", json::object()}});
  const json range = TensorFeature({2}, "float32");
  return DictFeature({
      {"metadata",
       DictFeature({{"video_name", text},
                    {"width", TensorFeature({}, "int32")},
                    {"height", TensorFeature({}, "int32")},
                    {"num_frames", TensorFeature({}, "int32")},
                    {"num_instances", TensorFeature({}, "uint16")},
                    {"depth_range", range},
                    {"forward_flow_range", range},
                    {"backward_flow_range", range}})},
      {"camera",
       DictFeature({{"focal_length", TensorFeature({}, "float32")},
                    {"sensor_width", TensorFeature({}, "float32")},
                    {"field_of_view", TensorFeature({}, "float32")},
                    {"positions", TensorFeature({frames, 3}, "float32")},
                    {"quaternions", TensorFeature({frames, 4}, "float32")}})},
      {"video",
       Feature("video_feature",
               "Video",
               {{"video",
                 {{"shape", Shape({frames, size, size, 3})},
                  {"dtype", "uint8"},
                  {"encodingFormat", "png"}}}})},
      {"forward_flow",
       SequenceFeature(TensorFeature({size, size, 2}, "uint16"), frames)},
      {"backward_flow",
       SequenceFeature(TensorFeature({size, size, 2}, "uint16"), frames)},
      {"depth",
       SequenceFeature(Feature("image_feature",
                               "Image",
                               {{"image",
                                 {{"shape", Shape({size, size, 1})},
                                  {"dtype", "uint16"},
                                  {"encodingFormat", "png"}}}}),
                       frames)},
  });
}

}  // namespace tfds

}  // namespace

void WriteKubricTfds(const fs::path& raw_root,
                     const fs::path& dir,
                     int size,
                     const std::string& dataset) {
  std::vector<fs::path> videos;
  for (const auto& entry : fs::directory_iterator(raw_root)) {
    if (entry.is_directory()) videos.push_back(entry.path());
  }
  std::sort(videos.begin(), videos.end());
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) throw FileError(dir, "cannot create folder: " + error.message());
  const int shards = videos.size() > 1 ? 2 : 1;
  std::vector<Bytes> shard_bytes(shards);
  std::vector<int> shard_lengths(shards, 0);
  int frames = 0;
  for (size_t v = 0; v < videos.size(); ++v) {
    AppendTfRecord(shard_bytes[v % shards], tfds::VideoRecord(videos[v], size));
    ++shard_lengths[v % shards];
    frames =
        tfds::ReadJson(videos[v] / "metadata.json")["metadata"]["num_frames"]
            .get<int>();
  }
  json lengths = json::array();
  uint64_t total = 0;
  for (int k = 0; k < shards; ++k) {
    char name[64];
    std::snprintf(
        name, sizeof(name), "-train.tfrecord-%05d-of-%05d", k, shards);
    WriteFileBytes(dir / (dataset + name), shard_bytes[k]);
    lengths.push_back(std::to_string(shard_lengths[k]));
    total += shard_bytes[k].size();
  }
  WriteFileBytes(dir / "features.json",
                 AsBytes(tfds::FeaturesJson(frames, size).dump(4)));
  const std::string config = std::to_string(size) + "x" + std::to_string(size);
  const json info = {{"name", dataset},
                     {"configName", config},
                     {"version", "1.0.0"},
                     {"fileFormat", "tfrecord"},
                     {"splits",
                      {{{"name", "train"},
                        {"shardLengths", lengths},
                        {"numBytes", std::to_string(total)}}}}};
  WriteFileBytes(dir / "dataset_info.json", AsBytes(info.dump(4)));
}

void SynthKubric(const SynthOptions& options) {
  if (options.tfds) {
    // The raw videos first, in a scratch folder of the output that is
    // removed once their TFDS form is written.
    SynthOptions raw = options;
    raw.tfds = false;
    raw.out = options.out / ".raw_videos";
    SynthKubric(raw);
    WriteKubricTfds(
        raw.out, options.out / "movi_f" / "512x512" / "1.0.0", kSynthSize);
    fs::remove_all(raw.out);
    return;
  }
  const Scene scene = MakeSynthScene(options.seed);
  const double centre = (kSynthSize - 1) / 2.0;
  const PinholeCamera pinhole =
      PinholeCamera::SquarePixels(kSynthSize,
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
