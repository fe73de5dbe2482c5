#include "formats/dynamic_replica_annotations.h"

#include "formats/file_error.h"

#include <Eigen/SVD>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <zlib.h>

namespace panconvert {

namespace fs = std::filesystem;
using nlohmann::json;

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

// A decompressed annotation index larger than this is refused rather than
// allocated (the valid split's index is tens of MB).
constexpr uint64_t kMaxAnnotationBytes = uint64_t{4} << 30;

// Largest accepted image side (guards allocations from a corrupt index).
constexpr int kMaxImageSide = 1 << 15;

// Stored rotations are float32 values: accepted when orthonormal to this and
// then projected onto the nearest rotation.
constexpr double kRotationTolerance = 1e-4;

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

class RecordParser {
 public:
  RecordParser(fs::path index, fs::path split_dir)
      : index_(std::move(index)), split_dir_(std::move(split_dir)) {}

  DynamicReplicaFrame Parse(const json& record, size_t i) const {
    context_ = "record " + std::to_string(i);
    if (!record.is_object()) Fail("is not a JSON object");
    DynamicReplicaFrame v;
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
                      DynamicReplicaFrame& v) const {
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

}  // namespace

DynamicReplicaSequences ReadDynamicReplicaAnnotations(
    const fs::path& index, const fs::path& split_dir) {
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
  const RecordParser parser(index, split_dir);
  DynamicReplicaSequences views;
  for (size_t i = 0; i < records.size(); ++i) {
    DynamicReplicaFrame v = parser.Parse(records[i], i);
    views[{v.sequence, v.camera_name}].push_back(std::move(v));
  }
  for (auto& [key, list] : views) {
    std::sort(list.begin(),
              list.end(),
              [](const DynamicReplicaFrame& a, const DynamicReplicaFrame& b) {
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

Bytes GzipText(const std::string& text) {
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

}  // namespace panconvert
