#include "readers/kubric_tfds.h"

#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/tf_example.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <regex>
#include <set>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr float kBackgroundDistance = 1e9f;  // as readers/kubric.cc
constexpr int kMaxFrames = 10000;
// Longest metadata/video_name read while indexing.
constexpr uint64_t kMaxNameFeatureBytes = 1 << 16;

const std::regex& ShardPattern() {
  // <dataset>-<split>.tfrecord-NNNNN-of-MMMMM (tfds naming).
  static const std::regex pattern(
      "(.+)-([A-Za-z0-9_]+)\\.tfrecord-([0-9]{5})-of-([0-9]{5})");
  return pattern;
}

std::vector<fs::path> ListShards(const fs::path& dir) {
  return ListDirectory(dir, [](const std::string& name) {
    return std::regex_match(name, ShardPattern());
  });
}

bool IsTfdsDir(const fs::path& dir) {
  return IsDirectory(dir) && IsRegularFile(dir / "features.json") &&
         !ListShards(dir).empty();
}

void CollectTfdsDirs(const fs::path& dir,
                     int depth,
                     std::vector<fs::path>& out) {
  if (IsTfdsDir(dir)) {
    out.push_back(dir);
    return;
  }
  if (depth == 0 || !IsDirectory(dir)) return;
  for (const fs::path& child : ListDirectory(dir)) {
    if (IsDirectory(child)) CollectTfdsDirs(child, depth - 1, out);
  }
}

// ---- features.json: both layouts reduced to one description.

struct FeatureDesc {
  std::string cls;  // last component of the Python class name
  std::vector<int64_t> shape;
  std::string dtype;
  std::string encoding;  // Tensor "encoding" or Image/Video encoding format
  int64_t length = -1;   // Sequence
  std::shared_ptr<FeatureDesc> inner;    // Sequence
  std::map<std::string, json> children;  // FeaturesDict
};

[[noreturn]] void SpecFail(const fs::path& file,
                           const std::string& where,
                           const std::string& reason) {
  throw FileError(file, where + ": " + reason);
}

int64_t JsonInt(const json& value,
                const fs::path& file,
                const std::string& where) {
  if (value.is_number_integer()) return value.get<int64_t>();
  if (value.is_null()) return -1;  // an unknown dimension
  if (value.is_string()) {         // proto JSON writes int64 as strings
    try {
      size_t used = 0;
      const int64_t v = std::stoll(value.get<std::string>(), &used);
      if (used == value.get<std::string>().size()) return v;
    } catch (const std::exception&) {
    }
  }
  SpecFail(file, where, "not an integer: " + value.dump());
}

std::vector<int64_t> Shape(const json& shape,
                           const fs::path& file,
                           const std::string& where) {
  const json& dims =
      shape.is_object() ? shape.value("dimensions", json::array()) : shape;
  if (!dims.is_array()) SpecFail(file, where, "shape is not a list");
  std::vector<int64_t> out;
  for (const json& d : dims) out.push_back(JsonInt(d, file, where));
  return out;
}

std::string String(const json& object,
                   std::initializer_list<const char*> keys) {
  for (const char* key : keys) {
    if (object.contains(key) && object[key].is_string()) return object[key];
  }
  return "";
}

FeatureDesc Describe(const json& node,
                     const fs::path& file,
                     const std::string& where);

// A content object (legacy "content", the JSON of a proto "jsonFeature", or
// the body of a proto oneof) of class `cls`.
void FillContent(FeatureDesc& d,
                 const json& content,
                 bool legacy_dict,
                 const fs::path& file,
                 const std::string& where) {
  if (!content.is_object())
    SpecFail(file, where, "feature content is not an object");
  if (d.cls == "FeaturesDict") {
    const json& features =
        legacy_dict ? content : content.value("features", json::object());
    if (!features.is_object())
      SpecFail(file, where, "features is not an object");
    for (const auto& [name, child] : features.items()) d.children[name] = child;
    return;
  }
  if (d.cls == "Sequence") {
    if (!content.contains("feature"))
      SpecFail(file, where, "Sequence without feature");
    d.inner = std::make_shared<FeatureDesc>(
        Describe(content["feature"], file, where));
    if (content.contains("length"))
      d.length = JsonInt(content["length"], file, where);
    return;
  }
  if (content.contains("shape")) d.shape = Shape(content["shape"], file, where);
  d.dtype = String(content, {"dtype"});
  d.encoding =
      String(content, {"encoding", "encodingFormat", "encoding_format"});
}

FeatureDesc Describe(const json& node,
                     const fs::path& file,
                     const std::string& where) {
  if (!node.is_object()) SpecFail(file, where, "feature is not an object");
  FeatureDesc d;
  const std::string cls = String(node, {"pythonClassName", "type"});
  if (cls.empty()) SpecFail(file, where, "feature has no class name");
  d.cls = cls.substr(cls.rfind('.') + 1);
  if (node.contains("content")) {  // {"type", "content"} layout
    FillContent(d, node["content"], true, file, where);
    return d;
  }
  // Proto-JSON layout: the oneof body under its field name.
  for (const char* body :
       {"featuresDict", "tensor", "image", "video", "sequence"}) {
    if (node.contains(body)) {
      FillContent(d, node[body], false, file, where);
      return d;
    }
  }
  if (node.contains("jsonFeature")) {
    const json& text = node["jsonFeature"].value("json", json());
    if (!text.is_string()) SpecFail(file, where, "jsonFeature without json");
    json content;
    try {
      content = json::parse(text.get<std::string>());
    } catch (const json::exception& e) {
      SpecFail(file, where, std::string("jsonFeature.json: ") + e.what());
    }
    FillContent(d, content, true, file, where);
  }
  return d;  // Text, ClassLabel, ...: not read
}

const json* Child(const FeatureDesc& dict, const std::string& name) {
  const auto it = dict.children.find(name);
  return it == dict.children.end() ? nullptr : &it->second;
}

// A Sequence(length s) of `inner_cls` (h, w, channels) of `dtype`.
FeatureDesc SequenceOf(const json& node,
                       const std::string& inner_cls,
                       int channels,
                       const KubricTfdsSpec& spec,
                       const fs::path& file,
                       const std::string& where) {
  const FeatureDesc d = Describe(node, file, where);
  if (d.cls != "Sequence" || !d.inner || d.inner->cls != inner_cls) {
    SpecFail(file,
             where,
             "is a " + d.cls + ", expected Sequence(" + inner_cls + ")");
  }
  if (d.length != spec.frames) {
    SpecFail(file,
             where,
             "sequence length " + std::to_string(d.length) + " is not the " +
                 std::to_string(spec.frames) + " frames of video");
  }
  const std::vector<int64_t> want = {spec.height, spec.width, channels};
  if (d.inner->shape != want || d.inner->dtype != "uint16") {
    SpecFail(file,
             where,
             "expected " + inner_cls + " of shape (" +
                 std::to_string(spec.height) + ", " +
                 std::to_string(spec.width) + ", " + std::to_string(channels) +
                 ") uint16, got " + json(d.inner->shape).dump() + " " +
                 d.inner->dtype);
  }
  return *d.inner;
}

// Rendered size of the MOVi datasets (challenges/movi/movi_*_worker.py
// resolution flags; movi_f.py "Full resolution of 512x512").
int RenderedSize(const std::string& dataset) {
  static const std::map<std::string, int> sizes = {{"movi_a", 256},
                                                   {"movi_b", 256},
                                                   {"movi_c", 256},
                                                   {"movi_d", 256},
                                                   {"movi_e", 256},
                                                   {"movi_f", 512}};
  const auto it = sizes.find(dataset);
  return it == sizes.end() ? 0 : it->second;
}

void ReadDatasetInfo(KubricTfdsSpec& spec) {
  const fs::path path = spec.dir / "dataset_info.json";
  if (!IsRegularFile(path)) return;
  TextFile in = OpenTextFile(path);
  json info;
  try {
    info = json::parse(in);
  } catch (const json::exception& e) {
    throw FileError(path, std::string("not valid JSON: ") + e.what());
  }
  if (!info.is_object()) throw FileError(path, "is not a JSON object");
  spec.dataset = String(info, {"name"});
  spec.config = String(info, {"configName", "config_name"});
}

void SetSubsampling(KubricTfdsSpec& spec) {
  const int rendered = RenderedSize(spec.dataset);
  if (rendered == 0 || spec.width != spec.height ||
      rendered % spec.width != 0) {
    return;  // unknown: gt_step 0
  }
  spec.gt_step = rendered / spec.width;
  const int offset = (spec.gt_step - 1) / 2;
  spec.gt_offset_px = (offset + 0.5) / spec.gt_step - 0.5;
}

std::string RecordWhere(const KubricTfdsRecord& record) {
  return "record " + std::to_string(record.entry.index);
}

// Runs `fn`, re-throwing its FileError as one naming the shard and record.
template <typename Fn>
auto InRecord(const KubricTfdsRecord& record, Fn&& fn) {
  try {
    return fn();
  } catch (const FileError& e) {
    throw FileError(record.shard, RecordWhere(record) + ": " + e.reason());
  }
}

// metadata/video_name of a record, through the sparse index.
std::string ReadVideoName(const RandomAccessFile& file,
                          const KubricTfdsRecord& record) {
  const TfReadFn read = [&](uint64_t offset, uint8_t* out, size_t n) {
    file.ReadAt(record.entry.offset + offset, out, n);
  };
  const auto ranges =
      IndexTfExampleFeatures(record.entry.length, read, file.path());
  const auto it = ranges.find("metadata/video_name");
  if (it == ranges.end()) {
    throw FileError(file.path(), "has no metadata/video_name feature");
  }
  if (it->second.length > kMaxNameFeatureBytes) {
    throw FileError(file.path(), "metadata/video_name is over 64 KiB");
  }
  const Bytes bytes =
      file.ReadAt(record.entry.offset + it->second.offset, it->second.length);
  const TfFeature name =
      DecodeTfFeature(bytes, file.path(), "metadata/video_name");
  if (name.kind != TfFeatureKind::kBytes || name.bytes.size() != 1 ||
      name.bytes[0].empty()) {
    throw FileError(file.path(),
                    "metadata/video_name is not one non-empty text");
  }
  return std::string(name.bytes[0].begin(), name.bytes[0].end());
}

uint16_t LoadU16LE(const uint8_t* p) {
  return static_cast<uint16_t>(p[0] | (p[1] << 8));
}

}  // namespace

std::optional<fs::path> FindKubricTfdsDir(const fs::path& root) {
  std::vector<fs::path> found;
  CollectTfdsDirs(root, 3, found);
  if (found.empty()) return std::nullopt;
  if (found.size() > 1) {
    std::string names;
    for (const fs::path& dir : found) names += "\n  " + dir.string();
    throw FileError(
        root,
        "holds several TFDS data folders (features.json + *.tfrecord-* "
        "shards); pass one of them as --root:" +
            names);
  }
  return found.front();
}

KubricTfdsSpec ReadKubricTfdsSpec(const fs::path& dir) {
  KubricTfdsSpec spec;
  spec.dir = dir;
  const fs::path file = dir / "features.json";
  TextFile in = OpenTextFile(file);
  json root;
  try {
    root = json::parse(in);
  } catch (const json::exception& e) {
    throw FileError(file, std::string("not valid JSON: ") + e.what());
  }
  const FeatureDesc top = Describe(root, file, "features");
  if (top.cls != "FeaturesDict")
    SpecFail(file, "features", "top level is not a FeaturesDict");
  const json* video = Child(top, "video");
  if (video == nullptr)
    SpecFail(file, "features", "has no \"video\" (not a MOVi dataset?)");
  const FeatureDesc v = Describe(*video, file, "video");
  if (v.cls != "Video" || v.shape.size() != 4 || v.shape[3] != 3 ||
      (!v.dtype.empty() && v.dtype != "uint8")) {
    SpecFail(file, "video", "expected Video of shape (s, h, w, 3) uint8");
  }
  if (v.shape[0] < 2 || v.shape[0] > kMaxFrames)
    SpecFail(file, "video", "needs 2 .. 10000 frames");
  CheckImageSize(file, v.shape[2], v.shape[1], "video");
  spec.frames = static_cast<int>(v.shape[0]);
  spec.height = static_cast<int>(v.shape[1]);
  spec.width = static_cast<int>(v.shape[2]);
  for (const char* field : {"forward_flow", "backward_flow"}) {
    const json* node = Child(top, field);
    if (node == nullptr) continue;
    const FeatureDesc t = SequenceOf(*node, "Tensor", 2, spec, file, field);
    const std::string encoding = t.encoding.empty() ? "none" : t.encoding;
    if (encoding != "none" && encoding != "bytes" && encoding != "zlib") {
      SpecFail(file, field, "unknown Tensor encoding \"" + encoding + "\"");
    }
    if (!spec.flow_encoding.empty() && spec.flow_encoding != encoding) {
      SpecFail(file, field, "encoding differs from the other flow's");
    }
    spec.flow_encoding = encoding;
    (std::string(field) == "forward_flow" ? spec.forward_flow
                                          : spec.backward_flow) = true;
  }
  if (const json* node = Child(top, "depth")) {
    const FeatureDesc image =
        SequenceOf(*node, "Image", 1, spec, file, "depth");
    if (!image.encoding.empty() && image.encoding != "png") {
      SpecFail(file, "depth", "encoding \"" + image.encoding + "\" is not png");
    }
    spec.depth = true;
  }
  if (const json* node = Child(top, "camera")) {
    const FeatureDesc camera = Describe(*node, file, "camera");
    spec.camera = camera.cls == "FeaturesDict" && Child(camera, "positions") &&
                  Child(camera, "quaternions") &&
                  Child(camera, "focal_length") &&
                  Child(camera, "sensor_width");
  }
  ReadDatasetInfo(spec);
  SetSubsampling(spec);
  return spec;
}

KubricTfdsIndex IndexKubricTfdsRecords(const KubricTfdsSpec& spec) {
  KubricTfdsIndex index;
  for (const fs::path& shard : ListShards(spec.dir)) {
    std::smatch match;
    const std::string name = shard.filename().string();
    std::regex_match(name, match, ShardPattern());
    std::vector<TfRecordEntry> entries;
    std::unique_ptr<RandomAccessFile> file;
    try {
      file = std::make_unique<RandomAccessFile>(shard);
      entries = IndexTfRecords(*file);
    } catch (const FileError& e) {
      index.errors.push_back({shard, -1, e});
      continue;
    }
    for (const TfRecordEntry& entry : entries) {
      KubricTfdsRecord record{shard, match[2].str(), entry, ""};
      try {
        record.video =
            InRecord(record, [&] { return ReadVideoName(*file, record); });
      } catch (const FileError& e) {
        index.errors.push_back({shard, static_cast<int64_t>(entry.index), e});
        continue;
      }
      index.records.push_back(std::move(record));
    }
  }
  return index;
}

KubricTfdsVideo::KubricTfdsVideo(const KubricTfdsRecord& record,
                                 const KubricTfdsSpec& spec)
    : spec_(spec), name_(record.shard.string() + " " + RecordWhere(record)) {
  InRecord(record, [&] {
    const RandomAccessFile file(record.shard);
    bytes_ = ReadTfRecord(file, record.entry);
    example_ = DecodeTfExample(bytes_, record.shard);
    return 0;
  });
}

const TfFeature& KubricTfdsVideo::Feature(const std::string& key) const {
  const auto it = example_.find(key);
  if (it == example_.end())
    throw FileError(name_, "has no feature \"" + key + "\"");
  return it->second;
}

std::vector<float> KubricTfdsVideo::Floats(const std::string& key,
                                           size_t count) const {
  std::vector<float> values = FloatValues(Feature(key), name_, key);
  if (values.size() != count) {
    throw FileError(name_,
                    "feature \"" + key + "\" holds " +
                        std::to_string(values.size()) + " values, expected " +
                        std::to_string(count));
  }
  for (const float v : values) {
    if (!std::isfinite(v))
      throw FileError(name_, "feature \"" + key + "\" is not finite");
  }
  return values;
}

SampleImage KubricTfdsVideo::Frame(int t) const {
  const TfFeature& video = Feature("video");
  if (video.kind != TfFeatureKind::kBytes ||
      video.bytes.size() != size_t(spec_.frames)) {
    throw FileError(name_,
                    "video does not hold " + std::to_string(spec_.frames) +
                        " encoded frames");
  }
  const ByteSpan bytes = video.bytes.at(t);
  const std::string frame = "video frame " + std::to_string(t);
  const ImageHeader header = CheckImage(bytes, name_.string() + " " + frame);
  if (header.width != spec_.width || header.height != spec_.height) {
    throw FileError(name_,
                    frame + " is " + std::to_string(header.width) + "x" +
                        std::to_string(header.height) +
                        ", features.json says " + std::to_string(spec_.width) +
                        "x" + std::to_string(spec_.height));
  }
  SampleImage image;
  image.bytes.assign(bytes.begin(), bytes.end());
  image.ext =
      DetectImageCodec(bytes, name_) == ImageCodec::kJpeg ? "jpg" : "png";
  image.size = {header.width, header.height};
  return image;
}

KubricRange KubricTfdsVideo::Range(const std::string& field) const {
  const std::vector<float> v = Floats("metadata/" + field + "_range", 2);
  if (v[1] < v[0])
    throw FileError(name_, "metadata/" + field + "_range: max < min");
  return {v[0], v[1]};
}

FlowField KubricTfdsVideo::Flow(const std::string& field, int t) const {
  const size_t pixels = size_t(spec_.width) * spec_.height;
  std::vector<uint16_t> codes(2 * pixels);
  const TfFeature& feature = Feature(field);
  if (spec_.flow_encoding == "none") {
    const std::vector<int64_t> values = Int64Values(
        feature, uint64_t(t) * 2 * pixels, 2 * pixels, name_, field);
    for (size_t i = 0; i < values.size(); ++i) {
      if (values[i] < 0 || values[i] > 65535) {
        throw FileError(name_,
                        field + " holds " + std::to_string(values[i]) +
                            ", not a uint16 code");
      }
      codes[i] = static_cast<uint16_t>(values[i]);
    }
  } else {
    if (feature.kind != TfFeatureKind::kBytes ||
        feature.bytes.size() != size_t(spec_.frames)) {
      throw FileError(name_,
                      field + " does not hold " + std::to_string(spec_.frames) +
                          " byte strings (encoding " + spec_.flow_encoding +
                          ")");
    }
    const ByteSpan stored = feature.bytes.at(t);
    Bytes raw(4 * pixels);
    const bool ok =
        spec_.flow_encoding == "bytes"
            ? stored.size() == raw.size() &&
                  (std::copy(stored.begin(), stored.end(), raw.begin()), true)
            : InflateZlibExact(stored, raw.data(), raw.size());
    if (!ok) {
      throw FileError(name_,
                      field + " frame " + std::to_string(t) +
                          " does not hold " + std::to_string(raw.size()) +
                          " bytes of uint16 codes");
    }
    for (size_t i = 0; i < codes.size(); ++i)
      codes[i] = LoadU16LE(raw.data() + 2 * i);
  }
  const KubricRange range = Range(field);
  const double scale = (range.max - range.min) / 65535.0;
  FlowField out;
  out.flow.create(spec_.height, spec_.width, CV_32FC2);
  out.valid = cv::Mat(spec_.height, spec_.width, CV_8U, cv::Scalar(kValid));
  for (int y = 0; y < spec_.height; ++y) {
    cv::Vec2f* f = out.flow.ptr<cv::Vec2f>(y);
    const uint16_t* c = codes.data() + size_t(y) * spec_.width * 2;
    for (int x = 0; x < spec_.width; ++x) {
      // Channel 0 = delta_row (v), channel 1 = delta_col (u).
      f[x] = cv::Vec2f(static_cast<float>(c[2 * x + 1] * scale + range.min),
                       static_cast<float>(c[2 * x] * scale + range.min));
    }
  }
  return out;
}

cv::Mat KubricTfdsVideo::Distance(int t) const {
  const TfFeature& depth = Feature("depth");
  if (depth.kind != TfFeatureKind::kBytes ||
      depth.bytes.size() != size_t(spec_.frames)) {
    throw FileError(
        name_, "depth does not hold " + std::to_string(spec_.frames) + " PNGs");
  }
  const std::string frame = "depth frame " + std::to_string(t);
  const cv::Mat codes =
      DecodeImage(depth.bytes.at(t), name_.string() + " " + frame);
  if (codes.type() != CV_16UC1 || codes.cols != spec_.width ||
      codes.rows != spec_.height) {
    throw FileError(name_,
                    frame + " is not a " + std::to_string(spec_.width) + "x" +
                        std::to_string(spec_.height) + " 16-bit grey PNG");
  }
  const KubricRange range = Range("depth");
  const double scale = (range.max - range.min) / 65535.0;
  cv::Mat out(codes.size(), CV_32F);
  for (int y = 0; y < out.rows; ++y) {
    const uint16_t* c = codes.ptr<uint16_t>(y);
    float* d = out.ptr<float>(y);
    for (int x = 0; x < out.cols; ++x) {
      const float v = static_cast<float>(c[x] * scale + range.min);
      d[x] = std::isfinite(v) && v < kBackgroundDistance
                 ? v
                 : std::numeric_limits<float>::quiet_NaN();
    }
  }
  return out;
}

double KubricTfdsVideo::DistanceStep() const {
  const KubricRange range = Range("depth");
  return (range.max - range.min) / 65535.0;
}

KubricCamera KubricTfdsVideo::Camera() const {
  const size_t n = size_t(spec_.frames);
  const std::vector<float> p = Floats("camera/positions", 3 * n);
  const std::vector<float> q = Floats("camera/quaternions", 4 * n);
  return KubricCameraFromValues(Floats("camera/focal_length", 1)[0],
                                Floats("camera/sensor_width", 1)[0],
                                std::vector<double>(p.begin(), p.end()),
                                std::vector<double>(q.begin(), q.end()),
                                name_);
}

std::shared_ptr<const KubricTfdsVideo> LoadKubricTfdsVideo(
    const KubricTfdsRecord& record, const KubricTfdsSpec& spec) {
  // Keyed by the record's stored data CRC too (4 bytes read per call), so a
  // shard rewritten in place is read again (file times can be too coarse
  // to tell).
  struct Cached {
    fs::path shard;
    uint64_t offset = 0;
    uint64_t length = 0;
    uint32_t crc = 0;
    std::shared_ptr<const KubricTfdsVideo> video;
  };
  thread_local Cached last;
  uint32_t crc = 0;
  InRecord(record, [&] {
    const RandomAccessFile file(record.shard);
    file.ReadAt(record.entry.offset + record.entry.length, &crc, sizeof(crc));
    return 0;
  });
  if (last.video && last.shard == record.shard &&
      last.offset == record.entry.offset &&
      last.length == record.entry.length && last.crc == crc) {
    return last.video;
  }
  last.video.reset();  // the previous record's memory first
  auto video = std::make_shared<const KubricTfdsVideo>(record, spec);
  last = {record.shard, record.entry.offset, record.entry.length, crc, video};
  return video;
}

}  // namespace panconvert
