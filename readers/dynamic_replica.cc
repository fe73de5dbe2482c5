#include "readers/dynamic_replica.h"

#include "core/depth_flow.h"
#include "core/disparity.h"
#include "core/pair_selection.h"
#include "core/pose.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/png16.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <stdexcept>
#include <tuple>
#include <zlib.h>

namespace panconvert {

PinholeCamera PinholeFromPyTorch3DNdc(const Vector2d& focal_length,
                                      const Vector2d& principal_point,
                                      std::string_view intrinsics_format,
                                      int width,
                                      int height) {
  if (width <= 0 || height <= 0) {
    throw std::invalid_argument("PyTorch3D camera needs a positive image size");
  }
  if (!focal_length.allFinite() || !principal_point.allFinite() ||
      focal_length.x() <= 0.0 || focal_length.y() <= 0.0) {
    throw std::invalid_argument(
        "PyTorch3D focal_length must be finite and positive and "
        "principal_point finite");
  }
  const Vector2d half(width / 2.0, height / 2.0);
  Vector2d scale;
  if (intrinsics_format == "ndc_isotropic") {
    scale = Vector2d::Constant(std::min(half.x(), half.y()));
  } else if (intrinsics_format == "ndc_norm_image_bounds") {
    scale = half;
  } else {
    throw std::invalid_argument(
        "unknown intrinsics_format '" + std::string(intrinsics_format) +
        "' (PyTorch3D knows ndc_isotropic and ndc_norm_image_bounds)");
  }
  PinholeCamera camera;
  camera.width = width;
  camera.height = height;
  camera.fx = focal_length.x() * scale.x();
  camera.fy = focal_length.y() * scale.y();
  // PyTorch3D screen space has pixel centres at i + 0.5; ours at i.
  camera.cx = half.x() - principal_point.x() * scale.x() - 0.5;
  camera.cy = half.y() - principal_point.y() * scale.y() - 0.5;
  return camera;
}

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr std::string_view kDataset = "dynamic_replica";

// The authors' loader (dynamic_stereo datasets/dynamic_stereo_datasets.py):
// depth_eps = 1e-5, depth below it has no disparity; valid_disp = disp < 512.
constexpr double kDepthEps = 1e-5;
constexpr double kMaxStereoDisparity = 512.0;

// Relative depth tolerance of the posed occlusion test: rendered depth
// (DESIGN.md §2), as tartanair.cc.
constexpr double kPosedOcclusionThreshold = 0.01;

// A decompressed annotation index larger than this is refused rather than
// allocated (the valid split's index is tens of MB).
constexpr uint64_t kMaxAnnotationBytes = uint64_t{4} << 30;

// Largest accepted image side (guards allocations from a corrupt index).
constexpr int kMaxImageSide = 1 << 15;

// Stereo needs a rectified pair: same rotation and intrinsics, right centre
// on the left camera's +x axis. Tolerances allow float32-stored values.
constexpr double kRigRotationToleranceDegrees = 1e-3;
constexpr double kRigOffAxisTolerance = 1e-3;  // relative to the baseline
constexpr double kRigIntrinsicsTolerancePx = 1e-3;

// Stored rotations are float32 values: accepted when orthonormal to this and
// then projected onto the nearest rotation.
constexpr double kRotationTolerance = 1e-4;

constexpr const char* kValidRuleFlow =
    "flow_<direction>_mask PNG != 0 (the notebook multiplies the flow by the "
    "mask); finite; |u|, |v| < flow_bound_px";
constexpr const char* kValidRuleFlowNoMask =
    "record has no flow mask: finite; |u|, |v| < flow_bound_px";
constexpr const char* kValidRuleStereo =
    "d = fx * baseline / depth (planar depth of img0's camera, baseline = "
    "distance of the converted left/right optical centres): valid where "
    "depth >= 1e-5 (the authors' depth_eps) and 0 < d < 512 (the authors' "
    "valid_disp); the target may be occluded or out of view";
constexpr const char* kValidRulePosed =
    "posed: depth + PyTorch3D cameras converted to OpenCV -> flow by "
    "reprojection; invalid where depth0 < 1e-5, the point is behind camera 1 "
    "or out of view, or depth1 disagrees by more than 1 % (occlusion); "
    "moving objects are not modelled";

enum class PairKind { kFlow, kLeftToRight, kRightToLeft, kPosed };

// One FrameAnnotation record, converted.
struct ViewRecord {
  size_t index = 0;  // position in the index, for messages
  std::string sequence;
  std::string camera_name;  // "left" / "right"
  int frame = 0;
  fs::path image;
  cv::Size size;   // image.size
  fs::path depth;  // empty when the record has none
  double depth_scale = 1.0;
  PinholeCamera camera;
  Rigid3d cam_from_world;
  bool has_viewpoint = false;
  fs::path flow_forward, flow_forward_mask;
  fs::path flow_backward, flow_backward_mask;
};

struct DynamicReplicaEntry {
  PlannedSample planned;
  PairKind kind = PairKind::kFlow;
  std::string split;
  std::string camera;  // img0's camera
  SourcePath index;    // the .jgz (named in rig errors)
  SourcePath image0, image1;
  SourcePath flow, mask;  // kFlow; mask empty when the record has none
  SourcePath depth0, depth1;
  double depth_scale0 = 1.0, depth_scale1 = 1.0;
  cv::Size size0, size1;     // image.size of the two records
  bool has_cameras = false;  // both records have a viewpoint
  PinholeCamera camera0, camera1;
  Rigid3d cam0_from_world, cam1_from_world;
  int frame = 0;
  std::string sequence;
  double covisibility = 0.0;
  std::string reverse_key;
};

// ---------------------------------------------------------------------------
// gzip.

std::string GunzipFile(const fs::path& path) {
  const Bytes compressed = ReadFileBytes(path);
  z_stream stream{};
  // 15 + 32: zlib or gzip header, detected.
  if (inflateInit2(&stream, 15 + 32) != Z_OK) {
    throw FileError(path, "cannot initialise zlib");
  }
  std::string out;
  stream.next_in =
      const_cast<Bytef*>(reinterpret_cast<const Bytef*>(compressed.data()));
  stream.avail_in = static_cast<uInt>(compressed.size());
  if (compressed.size() != stream.avail_in) {
    inflateEnd(&stream);
    throw FileError(path, "compressed index larger than 4 GiB");
  }
  char buffer[1 << 16];
  int status = Z_OK;
  while (true) {
    stream.next_out = reinterpret_cast<Bytef*>(buffer);
    stream.avail_out = sizeof(buffer);
    status = inflate(&stream, Z_NO_FLUSH);
    if (status != Z_OK && status != Z_STREAM_END) break;
    out.append(buffer, sizeof(buffer) - stream.avail_out);
    if (out.size() > kMaxAnnotationBytes) {
      inflateEnd(&stream);
      throw FileError(path, "decompresses to more than 4 GiB; refused");
    }
    if (status == Z_STREAM_END) {
      // Concatenated gzip members are one stream to Python's gzip module.
      if (stream.avail_in == 0) break;
      if (inflateReset(&stream) != Z_OK) break;
      continue;
    }
    if (stream.avail_in == 0 && stream.avail_out != 0) {
      status = Z_BUF_ERROR;
      break;
    }
  }
  const std::string message = stream.msg != nullptr ? stream.msg : "";
  inflateEnd(&stream);
  if (status != Z_STREAM_END) {
    throw FileError(path,
                    status == Z_BUF_ERROR
                        ? "gzip stream is truncated"
                        : "gzip stream is corrupt" +
                              (message.empty() ? "" : ": " + message));
  }
  return out;
}

Bytes GzipBytes(const std::string& text) {
  z_stream stream{};
  // 15 + 16: gzip wrapper, mtime 0 (deterministic bytes).
  if (deflateInit2(&stream, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) !=
      Z_OK) {
    throw std::runtime_error("cannot initialise zlib");
  }
  Bytes out(deflateBound(&stream, text.size()));
  stream.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(text.data()));
  stream.avail_in = static_cast<uInt>(text.size());
  stream.next_out = reinterpret_cast<Bytef*>(out.data());
  stream.avail_out = static_cast<uInt>(out.size());
  const int status = deflate(&stream, Z_FINISH);
  out.resize(stream.total_out);
  deflateEnd(&stream);
  if (status != Z_STREAM_END) throw std::runtime_error("gzip failed");
  return out;
}

// ---------------------------------------------------------------------------
// The annotation index.

class RecordParser {
 public:
  RecordParser(fs::path index, fs::path split_dir)
      : index_(std::move(index)), split_dir_(std::move(split_dir)) {}

  ViewRecord Parse(const json& record, size_t i) const {
    context_ = "record " + std::to_string(i);
    if (!record.is_object()) Fail("is not a JSON object");
    ViewRecord v;
    v.index = i;
    v.sequence = String(record, "sequence_name");
    context_ += " (sequence " + v.sequence + ")";
    v.frame = Int(record, "frame_number");
    v.camera_name = String(record, "camera_name");
    if (v.camera_name != "left" && v.camera_name != "right") {
      Fail("camera_name '" + v.camera_name + "' is not left or right");
    }
    context_ = "record " + std::to_string(i) + " (sequence " + v.sequence +
               " frame " + std::to_string(v.frame) + " " + v.camera_name + ")";
    const json& image = Object(record, "image");
    v.image = PathOf(image, "path", "image.path");
    const json& size = Member(image, "size", "image.size");
    if (!size.is_array() || size.size() != 2 || !size[0].is_number_integer() ||
        !size[1].is_number_integer()) {
      Fail("image.size must be [H, W] integers");
    }
    const int64_t h = size[0].get<int64_t>();
    const int64_t w = size[1].get<int64_t>();
    if (h <= 0 || w <= 0 || h > kMaxImageSide || w > kMaxImageSide) {
      Fail("image.size [" + std::to_string(h) + ", " + std::to_string(w) +
           "] is not a plausible [H, W]");
    }
    v.size = cv::Size(static_cast<int>(w), static_cast<int>(h));
    if (record.contains("depth") && !record["depth"].is_null()) {
      const json& depth = Object(record, "depth");
      v.depth = PathOf(depth, "path", "depth.path");
      if (depth.contains("scale_adjustment") &&
          !depth["scale_adjustment"].is_null()) {
        v.depth_scale = Number(depth, "scale_adjustment", "depth.");
        if (!(v.depth_scale > 0.0) || !std::isfinite(v.depth_scale)) {
          Fail("depth.scale_adjustment must be positive");
        }
      }
    }
    if (record.contains("viewpoint") && !record["viewpoint"].is_null()) {
      ParseViewpoint(Object(record, "viewpoint"),
                     static_cast<int>(w),
                     static_cast<int>(h),
                     v);
    }
    v.flow_forward = OptionalPath(record, "flow_forward");
    v.flow_forward_mask = OptionalPath(record, "flow_forward_mask");
    v.flow_backward = OptionalPath(record, "flow_backward");
    v.flow_backward_mask = OptionalPath(record, "flow_backward_mask");
    return v;
  }

 private:
  [[noreturn]] void Fail(const std::string& reason) const {
    throw FileError(index_, context_ + ": " + reason);
  }

  const json& Member(const json& object,
                     const char* name,
                     const std::string& what) const {
    const auto it = object.find(name);
    if (it == object.end() || it->is_null()) Fail("missing field " + what);
    return *it;
  }
  const json& Object(const json& object, const char* name) const {
    const json& value = Member(object, name, name);
    if (!value.is_object()) Fail(std::string(name) + " is not an object");
    return value;
  }
  std::string String(const json& object, const char* name) const {
    const json& value = Member(object, name, name);
    if (!value.is_string()) Fail(std::string(name) + " is not a string");
    return value.get<std::string>();
  }
  int Int(const json& object, const char* name) const {
    const json& value = Member(object, name, name);
    if (!value.is_number_integer() || value.get<int64_t>() < 0 ||
        value.get<int64_t>() > 99999999) {
      Fail(std::string(name) + " is not a non-negative integer");
    }
    return static_cast<int>(value.get<int64_t>());
  }
  double Number(const json& object,
                const char* name,
                const std::string& prefix) const {
    const json& value = Member(object, name, prefix + name);
    if (!value.is_number()) Fail(prefix + name + " is not a number");
    return value.get<double>();
  }
  // Fixed-size array of numbers.
  std::vector<double> Numbers(const json& value,
                              size_t count,
                              const std::string& what) const {
    if (!value.is_array() || value.size() != count) {
      Fail(what + " must be an array of " + std::to_string(count) + " numbers");
    }
    std::vector<double> out;
    for (const json& item : value) {
      if (!item.is_number()) Fail(what + " holds a non-number");
      out.push_back(item.get<double>());
      if (!std::isfinite(out.back())) Fail(what + " holds a non-finite value");
    }
    return out;
  }

  fs::path Resolve(const std::string& relative, const std::string& what) const {
    const fs::path path(relative);
    if (relative.empty() || path.is_absolute()) {
      Fail(what + " '" + relative + "' is not a relative path");
    }
    for (const fs::path& part : path) {
      if (part == "..") Fail(what + " '" + relative + "' leaves the split");
    }
    return split_dir_ / path;
  }
  fs::path PathOf(const json& object,
                  const char* name,
                  const std::string& what) const {
    const json& value = Member(object, name, what);
    if (!value.is_string()) Fail(what + " is not a string");
    return Resolve(value.get<std::string>(), what);
  }
  // flow_forward etc.: null / absent, {"path": ...} (the notebook reads
  // record.flow_forward['path']) or a plain string (the dataclass annotation
  // says Optional[str]).
  fs::path OptionalPath(const json& record, const char* name) const {
    const auto it = record.find(name);
    if (it == record.end() || it->is_null()) return {};
    if (it->is_string()) return Resolve(it->get<std::string>(), name);
    if (it->is_object()) {
      return PathOf(*it, "path", std::string(name) + ".path");
    }
    Fail(std::string(name) + " is neither null, a path nor {\"path\": ...}");
  }

  void ParseViewpoint(const json& viewpoint,
                      int width,
                      int height,
                      ViewRecord& v) const {
    const json& r = Member(viewpoint, "R", "viewpoint.R");
    if (!r.is_array() || r.size() != 3) {
      Fail("viewpoint.R must be a 3x3 nested array");
    }
    Matrix3d rotation;
    for (int row = 0; row < 3; ++row) {
      const std::vector<double> values =
          Numbers(r[row], 3, "viewpoint.R row " + std::to_string(row));
      for (int col = 0; col < 3; ++col) rotation(row, col) = values[col];
    }
    const std::vector<double> t =
        Numbers(Member(viewpoint, "T", "viewpoint.T"), 3, "viewpoint.T");
    const std::vector<double> f =
        Numbers(Member(viewpoint, "focal_length", "viewpoint.focal_length"),
                2,
                "viewpoint.focal_length");
    const std::vector<double> p = Numbers(
        Member(viewpoint, "principal_point", "viewpoint.principal_point"),
        2,
        "viewpoint.principal_point");
    // Implicitron's ViewpointAnnotation default.
    std::string format = "ndc_norm_image_bounds";
    if (viewpoint.contains("intrinsics_format") &&
        !viewpoint["intrinsics_format"].is_null()) {
      format = String(viewpoint, "intrinsics_format");
    }
    try {
      CheckRotation(rotation, kRotationTolerance);
    } catch (const std::invalid_argument& e) {
      Fail(std::string("viewpoint.R is not a rotation: ") + e.what());
    }
    // float32-stored values: project onto the nearest rotation so that the
    // strict checks downstream hold.
    const Eigen::JacobiSVD<Matrix3d> svd(
        rotation, Eigen::ComputeFullU | Eigen::ComputeFullV);
    rotation = svd.matrixU() * svd.matrixV().transpose();
    try {
      v.camera = PinholeFromPyTorch3DNdc(
          Vector2d(f[0], f[1]), Vector2d(p[0], p[1]), format, width, height);
    } catch (const std::invalid_argument& e) {
      Fail(std::string("viewpoint: ") + e.what());
    }
    v.cam_from_world =
        CamFromWorldFromPyTorch3D(rotation, Vector3d(t[0], t[1], t[2]));
    v.has_viewpoint = true;
  }

  fs::path index_;
  fs::path split_dir_;
  mutable std::string context_;
};

fs::path IndexPath(const fs::path& root, const std::string& split) {
  return root / split / ("frame_annotations_" + split + ".jgz");
}

// (sequence, camera) -> records sorted by frame number.
using SequenceViews =
    std::map<std::pair<std::string, std::string>, std::vector<ViewRecord>>;

SequenceViews ReadIndex(const fs::path& root, const std::string& split) {
  const fs::path index = IndexPath(root, split);
  const std::string text = GunzipFile(index);
  json records;
  try {
    records = json::parse(text);
  } catch (const json::exception& e) {
    throw FileError(index, std::string("is not valid JSON: ") + e.what());
  }
  if (!records.is_array()) {
    throw FileError(index, "must hold a JSON list of frame annotations");
  }
  const RecordParser parser(index, root / split);
  SequenceViews views;
  for (size_t i = 0; i < records.size(); ++i) {
    ViewRecord v = parser.Parse(records[i], i);
    views[{v.sequence, v.camera_name}].push_back(std::move(v));
  }
  for (auto& [key, list] : views) {
    std::sort(
        list.begin(), list.end(), [](const ViewRecord& a, const ViewRecord& b) {
          return a.frame < b.frame;
        });
    for (size_t i = 1; i < list.size(); ++i) {
      if (list[i].frame == list[i - 1].frame) {
        throw FileError(index,
                        "records " + std::to_string(list[i - 1].index) +
                            " and " + std::to_string(list[i].index) +
                            " are both sequence " + key.first + " frame " +
                            std::to_string(list[i].frame) + " " + key.second);
      }
    }
  }
  return views;
}

std::string Frame(int f) {
  char buffer[16];
  std::snprintf(buffer, sizeof(buffer), "%04d", f);
  return buffer;
}

const ViewRecord* FindFrame(const std::vector<ViewRecord>& list, int frame) {
  const auto it = std::lower_bound(
      list.begin(), list.end(), frame, [](const ViewRecord& v, int f) {
        return v.frame < f;
      });
  return it != list.end() && it->frame == frame ? &*it : nullptr;
}

cv::Mat ReadDepth(const fs::path& path, double scale, const cv::Size& size) {
  cv::Mat depth = ReadDynamicReplicaDepthPng(path);
  if (depth.size() != size) {
    throw FileError(path,
                    "depth is " + std::to_string(depth.cols) + "x" +
                        std::to_string(depth.rows) + " but image.size says " +
                        std::to_string(size.width) + "x" +
                        std::to_string(size.height));
  }
  cv::Mat out;
  depth.convertTo(out, CV_64F, scale);
  return out;
}

// Depth below the authors' depth_eps (and NaN) carries no geometry: 0, which
// DepthPoseToFlow treats as "no depth".
cv::Mat ApplyDepthEps(cv::Mat depth) {
  for (int y = 0; y < depth.rows; ++y) {
    double* z = depth.ptr<double>(y);
    for (int x = 0; x < depth.cols; ++x) {
      if (!(z[x] >= kDepthEps)) z[x] = 0.0;
    }
  }
  return depth;
}

cv::Mat ReadFlowMaskValid(const fs::path& path, const cv::Size& size) {
  const Bytes bytes = ReadFileBytes(path);
  const cv::Mat mask = DecodeImage(bytes, path);
  if (mask.channels() != 1 ||
      (mask.depth() != CV_8U && mask.depth() != CV_16U)) {
    throw FileError(path,
                    "flow mask must be a single-channel 8- or 16-bit PNG");
  }
  if (mask.size() != size) {
    throw FileError(path,
                    "flow mask is " + std::to_string(mask.cols) + "x" +
                        std::to_string(mask.rows) + " but the flow is " +
                        std::to_string(size.width) + "x" +
                        std::to_string(size.height));
  }
  cv::Mat valid;
  cv::compare(mask, 0, valid, cv::CMP_NE);  // 255 where != 0
  return valid;
}

nlohmann::json Intrinsics(const PinholeCamera& c) {
  return CameraMatrixJson(c.fx, c.fy, c.cx, c.cy);
}

// Baseline of a rectified pair from the converted cameras; throws
// SampleError when the pair is not rectified (the d = f B / Z relation would
// not hold).
double RectifiedBaseline(const DynamicReplicaEntry& e,
                         const PinholeCamera& left,
                         const Rigid3d& left_from_world,
                         const PinholeCamera& right,
                         const Rigid3d& right_from_world) {
  const std::string what = e.index.string() + ": sequence " + e.sequence +
                           " frame " + std::to_string(e.frame) + ": ";
  const Matrix3d relative =
      right_from_world.rotation * left_from_world.rotation.transpose();
  const double angle = RotationAngleDegrees(relative);
  if (angle > kRigRotationToleranceDegrees) {
    throw SampleError(what + "left and right cameras differ by a rotation of " +
                      std::to_string(angle) + " degrees (not rectified)");
  }
  if (std::abs(left.fx - right.fx) > kRigIntrinsicsTolerancePx ||
      std::abs(left.fy - right.fy) > kRigIntrinsicsTolerancePx ||
      std::abs(left.cx - right.cx) > kRigIntrinsicsTolerancePx ||
      std::abs(left.cy - right.cy) > kRigIntrinsicsTolerancePx ||
      left.width != right.width || left.height != right.height) {
    throw SampleError(what + "left and right intrinsics differ");
  }
  const Vector3d left_centre =
      -left_from_world.rotation.transpose() * left_from_world.translation;
  const Vector3d right_centre =
      -right_from_world.rotation.transpose() * right_from_world.translation;
  // Right centre in the left camera frame: (B, 0, 0) for a rectified rig.
  const Vector3d offset =
      left_from_world.rotation * (right_centre - left_centre);
  const double baseline = offset.norm();
  if (!(offset.x() > 0.0) ||
      std::hypot(offset.y(), offset.z()) > kRigOffAxisTolerance * baseline) {
    throw SampleError(
        what +
        "the right camera centre is not on the left camera's +x axis "
        "(offset in the left frame " +
        std::to_string(offset.x()) + ", " + std::to_string(offset.y()) + ", " +
        std::to_string(offset.z()) + ")");
  }
  return baseline;
}

class DynamicReplicaSource : public EntrySampleSource<DynamicReplicaEntry> {
 public:
  DynamicReplicaSource(fs::path root,
                       std::vector<DynamicReplicaEntry> entries,
                       nlohmann::json byte_options)
      : EntrySampleSource(std::move(entries), std::move(byte_options)),
        root_(std::move(root)) {}

 protected:
  Sample ConvertEntry(const DynamicReplicaEntry& entry) const override {
    const SampleImage image0 = ReadSampleImage(entry.image0);
    const SampleImage image1 = ReadSampleImage(entry.image1);
    Sample sample;
    sample.key = entry.planned.key;
    std::string rule;
    nlohmann::json extra;
    extra["camera"] = entry.camera;
    const cv::Size& size0 = entry.size0;
    if (entry.kind == PairKind::kFlow) {
      sample.flow = ReadDynamicReplicaFlowPng(entry.flow);
      if (entry.mask.empty()) {
        rule = kValidRuleFlowNoMask;
        extra["flow_mask"] = "absent";
      } else {
        const cv::Mat mask =
            ReadFlowMaskValid(entry.mask, sample.flow.flow.size());
        cv::bitwise_and(sample.flow.valid, mask, sample.flow.valid);
        rule = kValidRuleFlow;
        extra["flow_mask"] = "png";
      }
    } else if (entry.kind == PairKind::kPosed) {
      const cv::Mat depth0 =
          ApplyDepthEps(ReadDepth(entry.depth0, entry.depth_scale0, size0));
      const cv::Mat depth1 = ApplyDepthEps(
          ReadDepth(entry.depth1, entry.depth_scale1, entry.size1));
      const Rigid3d cam1_from_cam0 =
          entry.cam1_from_world * entry.cam0_from_world.Inverse();
      DepthToFlowOptions options;
      options.occlusion_threshold = kPosedOcclusionThreshold;
      sample.flow = DepthPoseToFlow(entry.camera0,
                                    depth0,
                                    entry.camera1,
                                    cam1_from_cam0,
                                    DepthKind::kPlanarZ,
                                    depth1,
                                    options)
                        .flow;
      rule = kValidRulePosed;
      extra["T_10"] = PoseMatrixJson(cam1_from_cam0);
      extra["depth_unit"] = "m";
      extra["pose_unit"] = "m";
      extra["depth_kind"] = "planar_z";
      extra["covisibility"] = entry.covisibility;
      extra["occlusion_threshold"] = kPosedOcclusionThreshold;
    } else {
      const bool left = entry.kind == PairKind::kLeftToRight;
      const double baseline = left ? RectifiedBaseline(entry,
                                                       entry.camera0,
                                                       entry.cam0_from_world,
                                                       entry.camera1,
                                                       entry.cam1_from_world)
                                   : RectifiedBaseline(entry,
                                                       entry.camera1,
                                                       entry.cam1_from_world,
                                                       entry.camera0,
                                                       entry.cam0_from_world);
      const double focal = entry.camera0.fx;
      const cv::Mat depth = ReadDepth(entry.depth0, entry.depth_scale0, size0);
      cv::Mat disparity(depth.size(), CV_64FC1);
      for (int y = 0; y < depth.rows; ++y) {
        const double* z = depth.ptr<double>(y);
        double* d = disparity.ptr<double>(y);
        for (int x = 0; x < depth.cols; ++x) {
          d[x] = z[x] >= kDepthEps ? focal * baseline / z[x]
                                   : std::numeric_limits<double>::quiet_NaN();
        }
      }
      DisparityToFlowOptions options;
      options.max_disparity = kMaxStereoDisparity;
      sample.flow = DisparityToFlow(
          disparity,
          left ? StereoReference::kLeft : StereoReference::kRight,
          options);
      rule = kValidRuleStereo;
      extra["reference"] = left ? "left" : "right";
      extra["baseline"] = baseline;
      extra["focal_px"] = focal;
      extra["disparity_source"] = "depth";
      extra["depth_unit"] = "m";
    }
    CheckSameSize(image0.size,
                  sample.flow.flow.size(),
                  RelativeToRoot(root_, entry.image0));
    CheckSameSize(image1.size,
                  sample.flow.flow.size(),
                  RelativeToRoot(root_, entry.image1));
    if (image0.size != entry.size0 || image1.size != entry.size1) {
      throw SampleError(RelativeToRoot(root_, entry.image0) + " / " +
                        RelativeToRoot(root_, entry.image1) +
                        ": an image does not have its record's image.size");
    }
    FinalizeFlowField(sample.flow);
    sample.image0 = image0.bytes;
    sample.image1 = image1.bytes;
    sample.image0_ext = image0.ext;
    sample.image1_ext = image1.ext;
    sample.meta = BaseSampleMeta(entry.planned,
                                 entry.split,
                                 entry.reverse_key,
                                 image0.size,
                                 image1.size,
                                 rule);
    for (auto it = extra.begin(); it != extra.end(); ++it) {
      sample.meta[it.key()] = it.value();
    }
    sample.meta["sequence"] = entry.sequence;
    if (entry.has_cameras) {
      sample.meta["camera_model"] = "pinhole";
      sample.meta["K0"] = Intrinsics(entry.camera0);
      sample.meta["K1"] = Intrinsics(entry.camera1);
    }
    return sample;
  }

 private:
  fs::path root_;
};

std::string KeyPrefix(const std::string& sequence) {
  return std::string(kDataset) + "_" + sequence;
}

uint64_t EstimatedBytes(const cv::Size& size) {
  return uint64_t(size.width) * size.height * 12;
}

void AppendFlowEntries(const fs::path& root,
                       const std::string& split,
                       const std::vector<ViewRecord>& list,
                       std::vector<DynamicReplicaEntry>& entries) {
  for (const ViewRecord& v : list) {
    for (const bool forward : {true, false}) {
      const fs::path& flow = forward ? v.flow_forward : v.flow_backward;
      if (flow.empty()) continue;
      const ViewRecord* other = FindFrame(list, v.frame + (forward ? 1 : -1));
      if (other == nullptr) continue;  // flow towards an absent frame
      const std::string prefix = KeyPrefix(v.sequence) + "_" + v.camera_name;
      DynamicReplicaEntry e;
      e.kind = PairKind::kFlow;
      e.split = split;
      e.camera = v.camera_name;
      e.sequence = v.sequence;
      e.frame = v.frame;
      e.index = IndexPath(root, split);
      e.image0 = v.image;
      e.image1 = other->image;
      e.flow = flow;
      e.mask = forward ? v.flow_forward_mask : v.flow_backward_mask;
      e.size0 = v.size;
      e.size1 = other->size;
      e.has_cameras = v.has_viewpoint && other->has_viewpoint;
      e.camera0 = v.camera;
      e.camera1 = other->camera;
      e.planned.key = MakeSampleKey(prefix + "_" + Frame(v.frame) + "_" +
                                    Frame(other->frame));
      const bool reverse_shipped = forward ? !other->flow_backward.empty()
                                           : !other->flow_forward.empty();
      if (reverse_shipped) {
        e.reverse_key = MakeSampleKey(prefix + "_" + Frame(other->frame) + "_" +
                                      Frame(v.frame));
      }
      e.planned.dataset = std::string(kDataset);
      e.planned.task = TaskKind::kFlow;
      e.planned.source_paths = {RelativeToRoot(root, e.image0),
                                RelativeToRoot(root, e.image1),
                                RelativeToRoot(root, e.flow)};
      if (!e.mask.empty()) {
        e.planned.source_paths.push_back(RelativeToRoot(root, e.mask));
      }
      e.planned.source_paths.push_back(RelativeToRoot(root, e.index));
      e.planned.estimated_bytes = EstimatedBytes(v.size);
      entries.push_back(std::move(e));
    }
  }
}

void AppendStereoEntries(const fs::path& root,
                         const std::string& split,
                         const std::vector<ViewRecord>& lefts,
                         const std::vector<ViewRecord>& rights,
                         bool want_left,
                         bool want_right,
                         std::vector<DynamicReplicaEntry>& entries) {
  for (const ViewRecord& l : lefts) {
    const ViewRecord* r = FindFrame(rights, l.frame);
    if (r == nullptr || !l.has_viewpoint || !r->has_viewpoint) continue;
    const std::string prefix = KeyPrefix(l.sequence) + "_" + Frame(l.frame);
    const std::string l2r = MakeSampleKey(prefix + "_l2r");
    const std::string r2l = MakeSampleKey(prefix + "_r2l");
    const bool has_left = !l.depth.empty();
    const bool has_right = !r->depth.empty();
    for (const bool left : {true, false}) {
      if (left ? !(has_left && want_left) : !(has_right && want_right)) {
        continue;
      }
      const ViewRecord& v0 = left ? l : *r;
      const ViewRecord& v1 = left ? *r : l;
      DynamicReplicaEntry e;
      e.kind = left ? PairKind::kLeftToRight : PairKind::kRightToLeft;
      e.split = split;
      e.camera = v0.camera_name;
      e.sequence = l.sequence;
      e.frame = l.frame;
      e.index = IndexPath(root, split);
      e.image0 = v0.image;
      e.image1 = v1.image;
      e.depth0 = v0.depth;
      e.depth_scale0 = v0.depth_scale;
      e.size0 = v0.size;
      e.size1 = v1.size;
      e.has_cameras = true;
      e.camera0 = v0.camera;
      e.camera1 = v1.camera;
      e.cam0_from_world = v0.cam_from_world;
      e.cam1_from_world = v1.cam_from_world;
      e.planned.key = left ? l2r : r2l;
      if (has_left && has_right) e.reverse_key = left ? r2l : l2r;
      e.planned.dataset = std::string(kDataset);
      e.planned.task = TaskKind::kStereo;
      e.planned.source_paths = {RelativeToRoot(root, e.image0),
                                RelativeToRoot(root, e.image1),
                                RelativeToRoot(root, e.depth0),
                                RelativeToRoot(root, e.index)};
      e.planned.estimated_bytes = EstimatedBytes(v0.size);
      entries.push_back(std::move(e));
    }
  }
}

// Posed pairs of one camera of one sequence, both directions, chosen by
// SelectPosedPairs (reads each depth map once).
void AppendPosedEntries(const fs::path& root,
                        const std::string& split,
                        const std::vector<ViewRecord>& list,
                        std::vector<DynamicReplicaEntry>& entries) {
  std::vector<const ViewRecord*> frames;
  for (const ViewRecord& v : list) {
    if (v.has_viewpoint && !v.depth.empty()) frames.push_back(&v);
  }
  if (frames.size() < 2) return;
  const PosedPairSelection selection = SelectPosedPairsOfReadableViews(
      static_cast<int>(frames.size()), [&](int i) {
        const ViewRecord& v = *frames[i];
        return PosedView{
            v.camera,
            v.cam_from_world,
            ApplyDepthEps(ReadDepth(v.depth, v.depth_scale, v.size)),
            DepthKind::kPlanarZ};
      });
  for (const ScoredPair& pair : selection.pairs) {
    const ViewRecord& a = *frames[pair.frame0];
    const ViewRecord& b = *frames[pair.frame1];
    const std::string prefix =
        KeyPrefix(a.sequence) + "_" + a.camera_name + "_posed_";
    const std::string key_ab =
        MakeSampleKey(prefix + Frame(a.frame) + "_" + Frame(b.frame));
    const std::string key_ba =
        MakeSampleKey(prefix + Frame(b.frame) + "_" + Frame(a.frame));
    for (const bool forward : {true, false}) {
      const ViewRecord& v0 = forward ? a : b;
      const ViewRecord& v1 = forward ? b : a;
      DynamicReplicaEntry e;
      e.kind = PairKind::kPosed;
      e.split = split;
      e.camera = v0.camera_name;
      e.sequence = v0.sequence;
      e.frame = v0.frame;
      e.index = IndexPath(root, split);
      e.image0 = v0.image;
      e.image1 = v1.image;
      e.depth0 = v0.depth;
      e.depth1 = v1.depth;
      e.depth_scale0 = v0.depth_scale;
      e.depth_scale1 = v1.depth_scale;
      e.size0 = v0.size;
      e.size1 = v1.size;
      e.has_cameras = true;
      e.camera0 = v0.camera;
      e.camera1 = v1.camera;
      e.cam0_from_world = v0.cam_from_world;
      e.cam1_from_world = v1.cam_from_world;
      e.covisibility = pair.covisibility;
      e.planned.key = forward ? key_ab : key_ba;
      e.reverse_key = forward ? key_ba : key_ab;
      e.planned.dataset = std::string(kDataset);
      e.planned.task = TaskKind::kPosed;
      e.planned.source_paths = {RelativeToRoot(root, e.image0),
                                RelativeToRoot(root, e.image1),
                                RelativeToRoot(root, e.depth0),
                                RelativeToRoot(root, e.depth1),
                                RelativeToRoot(root, e.index)};
      e.planned.estimated_bytes = EstimatedBytes(v0.size);
      entries.push_back(std::move(e));
    }
  }
  const ViewRecord& first = *frames.front();
  PlannedSample base;
  base.dataset = std::string(kDataset);
  base.task = TaskKind::kPosed;
  base.estimated_bytes = EstimatedBytes(first.size);
  AppendPlanningRejects(
      entries,
      DroppedViewRejects(
          selection,
          base,
          root,
          KeyPrefix(first.sequence) + "_" + first.camera_name + "_posed_",
          static_cast<int>(frames.size()),
          [&](int i) { return Frame(frames[i]->frame); }));
}

// One planned reject per wanted task of a split whose annotation index
// cannot be read: its samples cannot be known without it.
std::vector<PlannedSample> UnreadableIndexRejects(const fs::path& root,
                                                  const std::string& split,
                                                  const ReaderOptions& options,
                                                  const FileError& error) {
  std::vector<PlannedSample> rejects;
  for (const TaskKind task :
       {TaskKind::kFlow, TaskKind::kStereo, TaskKind::kPosed}) {
    if (!options.WantsTask(task)) continue;
    PlannedSample planned;
    planned.key =
        MakeSampleKey(std::string(kDataset) + "_" + split + "_" +
                      std::string(TaskKindName(task)) + "_unreadable");
    planned.dataset = std::string(kDataset);
    planned.task = task;
    planned.source_paths = {SourcePathForReject(root, error.path())};
    rejects.push_back(PlanningReject(
        std::move(planned),
        error,
        "every " + std::string(TaskKindName(task)) + " sample of split " +
            split +
            " is dropped: they cannot be known without the index, so this "
            "one reject stands for them"));
  }
  return rejects;
}

std::unique_ptr<SampleSource> OpenDynamicReplica(const ReaderOptions& options) {
  CheckDatasetRoot(options.root, kDataset);
  const DatasetReader& reader = DynamicReplicaReader();
  CheckChoice(kDataset, "split", options.split, reader.splits);
  CheckChoice(kDataset, "pass", options.pass, reader.passes);
  CheckChoice(kDataset, "camera", options.camera, reader.cameras);
  const fs::path& root = options.root;
  std::vector<std::string> splits;
  for (const std::string_view split : reader.splits) {
    if (!options.split.empty() && options.split != split) continue;
    if (IsRegularFile(IndexPath(root, std::string(split)))) {
      splits.emplace_back(split);
    }
  }
  if (splits.empty()) {
    throw FileError(root,
                    options.split.empty()
                        ? "holds no Dynamic Replica index "
                          "(<split>/frame_annotations_<split>.jgz for train, "
                          "valid, test or real)"
                        : "holds no " + IndexPath(root, options.split)
                                            .lexically_relative(root)
                                            .generic_string());
  }
  const bool want_left = options.camera.empty() || options.camera == "left";
  const bool want_right = options.camera.empty() || options.camera == "right";
  std::vector<DynamicReplicaEntry> entries;
  for (const std::string& split : splits) {
    SequenceViews views;
    try {
      views = ReadIndex(root, split);
    } catch (const FileError& e) {
      AppendPlanningRejects(entries,
                            UnreadableIndexRejects(root, split, options, e));
      continue;
    }
    std::map<std::string,
             std::pair<const std::vector<ViewRecord>*,
                       const std::vector<ViewRecord>*>>
        sequences;
    for (const auto& [key, list] : views) {
      auto& slot = sequences[key.first];
      (key.second == "left" ? slot.first : slot.second) = &list;
    }
    for (const auto& [name, lists] : sequences) {
      for (const bool left : {true, false}) {
        const std::vector<ViewRecord>* list = left ? lists.first : lists.second;
        if (list == nullptr || !(left ? want_left : want_right)) continue;
        if (options.WantsTask(TaskKind::kFlow)) {
          AppendFlowEntries(root, split, *list, entries);
        }
        if (options.WantsTask(TaskKind::kPosed)) {
          AppendPosedEntries(root, split, *list, entries);
        }
      }
      if (options.WantsTask(TaskKind::kStereo) && lists.first != nullptr &&
          lists.second != nullptr) {
        AppendStereoEntries(root,
                            split,
                            *lists.first,
                            *lists.second,
                            want_left,
                            want_right,
                            entries);
      }
    }
  }
  if (entries.empty()) {
    throw FileError(root,
                    "holds no Dynamic Replica sample for the selected tasks, "
                    "split and camera (flow needs flow_forward / "
                    "flow_backward records, stereo left and right records "
                    "with depth and viewpoint)");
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
      {"camera", options.camera},
      {"depth_eps", kDepthEps},
      {"max_stereo_disparity", kMaxStereoDisparity},
      {"posed",
       {{"window", selection.window},
        {"min_covisibility", selection.min_covisibility},
        {"max_covisibility", selection.max_covisibility},
        {"pairs_per_frame", selection.pairs_per_frame},
        {"occlusion_threshold", kPosedOcclusionThreshold}}},
  };
  return std::make_unique<DynamicReplicaSource>(
      root, std::move(entries), std::move(byte_options));
}

// ---------------------------------------------------------------------------
// Synthetic generator.

// Half the native 1280 x 720 (the reader takes every intrinsic from the
// records, so the size only sets the cost); a principal point off the centre
// so that a sign error in the NDC conversion shows.
constexpr int kSynthWidth = 640;
constexpr int kSynthHeight = 360;
constexpr double kSynthFocalPx = 480.0;
constexpr double kSynthPrincipalNdcX = 0.02;
constexpr double kSynthPrincipalNdcY = -0.03;
constexpr double kSynthBaseline = 0.1;
constexpr double kSynthFps = 30.0;

json Vector3Json(const Vector3d& v) { return json::array({v[0], v[1], v[2]}); }

// The PyTorch3D viewpoint of an OpenCV camera: the inverse of the reader's
// conversion (R_p3d = R_cv^T S, T_p3d = S t_cv, S = diag(-1, -1, 1); f_ndc =
// f_px / s, p_ndc = (W/2 - (c + 0.5)) / s).
json ViewpointJson(const PinholeCamera& camera, const Rigid3d& cam_from_world) {
  const Matrix3d s = OpenCVFromCameraAxes(CameraAxes::kPyTorch3D);
  const Matrix3d r = cam_from_world.rotation.transpose() * s;
  const Vector3d t = s * cam_from_world.translation;
  const double scale = std::min(camera.width, camera.height) / 2.0;
  json rows = json::array();
  for (int i = 0; i < 3; ++i) {
    rows.push_back(json::array({r(i, 0), r(i, 1), r(i, 2)}));
  }
  return {
      {"R", rows},
      {"T", Vector3Json(t)},
      {"focal_length", json::array({camera.fx / scale, camera.fy / scale})},
      {"principal_point",
       json::array({(camera.width / 2.0 - (camera.cx + 0.5)) / scale,
                    (camera.height / 2.0 - (camera.cy + 0.5)) / scale})},
      {"intrinsics_format", "ndc_isotropic"},
  };
}

Bytes EncodeFlowMask(const CorrespondenceResult& gt) {
  cv::Mat mask(gt.status.size(), CV_8UC1);
  for (int y = 0; y < mask.rows; ++y) {
    for (int x = 0; x < mask.cols; ++x) {
      mask.at<uint8_t>(y, x) =
          static_cast<CorrespondenceStatus>(gt.status.at<uint8_t>(y, x)) ==
                  CorrespondenceStatus::kValid
              ? 255
              : 0;
    }
  }
  return EncodePng(mask);
}

Bytes EncodeFlow(const CorrespondenceResult& gt) {
  cv::Mat flow;
  gt.flow.convertTo(flow, CV_32FC2);
  return EncodeDynamicReplicaFlowPng(flow);
}

}  // namespace

SynthTrajectoryOptions DynamicReplicaSynthMotion() {
  SynthTrajectoryOptions motion;
  motion.step = 0.2;
  motion.turn_degrees = 2.0;
  return motion;
}

namespace {

void SynthDynamicReplica(const SynthOptions& options) {
  if (options.sequences < 1 || options.frames < 2) {
    throw std::invalid_argument(
        "synth dynamic_replica needs at least 1 sequence and 2 frames");
  }
  const Scene scene = MakeSynthScene(options.seed);
  PinholeCamera camera;
  camera.width = kSynthWidth;
  camera.height = kSynthHeight;
  camera.fx = camera.fy = kSynthFocalPx;
  const double scale = std::min(kSynthWidth, kSynthHeight) / 2.0;
  camera.cx = kSynthWidth / 2.0 - kSynthPrincipalNdcX * scale - 0.5;
  camera.cy = kSynthHeight / 2.0 - kSynthPrincipalNdcY * scale - 0.5;
  const std::string split = "valid";
  const fs::path split_dir = options.out / split;
  json records = json::array();
  SynthFrames frames_written(options,
                             2 * static_cast<uint64_t>(options.sequences) *
                                 static_cast<uint64_t>(options.frames));
  for (int s = 0; s < options.sequences; ++s) {
    char name[32];
    std::snprintf(name, sizeof(name), "raycast%03d-3_obj", s);
    const std::string sequence = name;
    const std::vector<Rigid3d> poses = SynthTrajectory(
        options.seed, s, options.frames, DynamicReplicaSynthMotion());
    std::map<std::string, std::vector<RayCastCamera>> cameras;
    for (int f = 0; f < options.frames; ++f) {
      StereoRig rig;
      rig.camera = camera;
      rig.left_from_world = poses[f];
      rig.baseline = kSynthBaseline;
      cameras["left"].push_back(rig.Left());
      cameras["right"].push_back(rig.Right());
    }
    // The index lists all left frames of a sequence, then all right frames
    // (the notebook: record 0 is left frame 0, record 300 right frame 0).
    for (const std::string side : {"left", "right"}) {
      const std::string dir_name = sequence + "_source_" + side;
      const fs::path dir = split_dir / dir_name;
      for (const char* sub : {"images",
                              "depths",
                              "masks",
                              "flow_forward",
                              "flow_forward_mask",
                              "flow_backward",
                              "flow_backward_mask"}) {
        fs::create_directories(dir / sub);
      }
      const std::vector<RayCastCamera>& views = cameras[side];
      for (int f = 0; f < options.frames; ++f) {
        const std::string frame = Frame(f);
        const RenderResult render = Render(scene, views[f]);
        const std::string image =
            dir_name + "/images/" + dir_name + "-" + frame + ".png";
        const std::string depth =
            dir_name + "/depths/" + dir_name + "_" + frame + ".geometric.png";
        const std::string mask =
            dir_name + "/masks/" + dir_name + "-" + frame + ".png";
        WriteFileBytes(split_dir / image, EncodePng(render.image));
        WriteFileBytes(split_dir / depth,
                       EncodeDynamicReplicaDepthPng(render.depth));
        // Foreground masks: the synthetic scene has no moving object.
        WriteFileBytes(
            split_dir / mask,
            EncodePng(cv::Mat::zeros(kSynthHeight, kSynthWidth, CV_8UC1)));
        json record = {
            {"sequence_name", sequence},
            {"frame_number", f},
            {"frame_timestamp", f / kSynthFps},
            {"image",
             {{"path", image},
              {"size", json::array({kSynthHeight, kSynthWidth})}}},
            {"depth",
             {{"path", depth},
              {"scale_adjustment", 1.0},
              {"mask_path", nullptr}}},
            {"mask", {{"path", mask}, {"mass", 0.0}}},
            {"viewpoint", ViewpointJson(camera, views[f].cam_from_world())},
            {"meta", nullptr},
            {"camera_name", side},
            {"instance_id_map_path", nullptr},
            {"flow_forward", nullptr},
            {"flow_forward_mask", nullptr},
            {"flow_backward", nullptr},
            {"flow_backward_mask", nullptr},
            // Long-range trajectories (torch files, left view only) are not
            // written: the reader does not use them.
            {"trajectories", nullptr},
        };
        const std::string flow_name = dir_name + "_" + frame + ".png";
        for (const bool forward : {true, false}) {
          const int other = forward ? f + 1 : f - 1;
          if (other < 0 || other >= options.frames) continue;
          const CorrespondenceResult gt =
              Correspondence(scene, views[f], views[other]);
          const std::string folder = forward ? "flow_forward" : "flow_backward";
          const std::string flow = dir_name + "/" + folder + "/" + flow_name;
          const std::string flow_mask =
              dir_name + "/" + folder + "_mask/" + flow_name;
          WriteFileBytes(split_dir / flow, EncodeFlow(gt));
          WriteFileBytes(split_dir / flow_mask, EncodeFlowMask(gt));
          record[folder] = {{"path", flow}};
          record[folder + "_mask"] = {{"path", flow_mask}};
        }
        records.push_back(std::move(record));
        frames_written.Written();
      }
    }
  }
  const std::string text = records.dump();
  WriteFileBytes(IndexPath(options.out, split), GzipBytes(text));
}

}  // namespace

const DatasetReader& DynamicReplicaReader() {
  static const DatasetReader reader{
      OpenDynamicReplica,
      SynthDynamicReplica,
      {"train", "valid", "test", "real"},
      {},
      {"left", "right"},
      "docs/datasets/dynamic_replica.md",
      {TaskKind::kFlow, TaskKind::kStereo, TaskKind::kPosed}};
  return reader;
}

}  // namespace panconvert
