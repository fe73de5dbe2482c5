#include "formats/format_registry.h"

#include "formats/camera_text.h"
#include "formats/colmap_model.h"
#include "formats/exr.h"
#include "formats/flo.h"
#include "formats/hdf5_dataset.h"
#include "formats/hypersim_csv.h"
#include "formats/image.h"
#include "formats/json_metadata.h"
#include "formats/npy.h"
#include "formats/pfm.h"
#include "formats/png16.h"
#include "formats/sintel.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace panconvert {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// ---------------------------------------------------------------- helpers

std::string FileName(const fs::path& path) { return path.filename().string(); }

bool EndsWith(const std::string& s, std::string_view suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool Contains(const fs::path& path, std::string_view part) {
  return path.generic_string().find(part) != std::string::npos;
}

bool StartsWith(ByteSpan head, std::string_view magic) {
  return head.size() >= magic.size() &&
         std::memcmp(head.data(), magic.data(), magic.size()) == 0;
}

bool HasFloTag(ByteSpan head) {
  if (head.size() < 4) return false;
  float tag;
  std::memcpy(&tag, head.data(), 4);
  return tag == kFloTag;
}

// Decodes just enough of an image header to know its PNG bit depth/channels.
std::optional<ImageHeader> PngHeaderFromHead(ByteSpan head) {
  if (head.size() < 29 || !StartsWith(head, "\x89PNG\r\n\x1a\n"))
    return std::nullopt;
  ImageHeader h;
  h.bit_depth = head[24];
  switch (head[25]) {
    case 0:
      h.channels = 1;
      break;
    case 2:
      h.channels = 3;
      break;
    case 4:
      h.channels = 2;
      break;
    case 6:
      h.channels = 4;
      break;
    default:
      h.channels = 3;
  }
  return h;
}

bool IsPng16(ByteSpan head, int channels) {
  const auto h = PngHeaderFromHead(head);
  return h && h->bit_depth == 16 && h->channels == channels;
}

json MatrixJson(const Eigen::MatrixXd& m) {
  json rows = json::array();
  for (int r = 0; r < m.rows(); ++r) {
    json row = json::array();
    for (int c = 0; c < m.cols(); ++c) row.push_back(m(r, c));
    rows.push_back(row);
  }
  return rows;
}

json NumberOrNull(double v) {
  return std::isfinite(v) ? json(v) : json(nullptr);
}

// Per-channel and overall statistics of a raster. `valid` (CV_8UC1) may be
// empty = every pixel valid. min/max are over finite values of valid pixels.
json RasterStats(const cv::Mat& values,
                 const cv::Mat& valid,
                 const std::vector<std::string>& channel_names) {
  const int channels = values.channels();
  cv::Mat as_double;
  values.reshape(1, values.rows).convertTo(as_double, CV_64F);
  std::vector<double> lo(channels, std::numeric_limits<double>::infinity());
  std::vector<double> hi(channels, -std::numeric_limits<double>::infinity());
  std::vector<int64_t> nan(channels, 0), inf(channels, 0);
  int64_t valid_count = 0, nan_pixels = 0, inf_pixels = 0;
  for (int y = 0; y < values.rows; ++y) {
    const double* row = as_double.ptr<double>(y);
    const uint8_t* mask = valid.empty() ? nullptr : valid.ptr<uint8_t>(y);
    for (int x = 0; x < values.cols; ++x) {
      const bool ok = mask == nullptr || mask[x] != 0;
      valid_count += ok;
      bool any_nan = false, any_inf = false;
      for (int c = 0; c < channels; ++c) {
        const double v = row[x * channels + c];
        if (std::isnan(v)) {
          ++nan[c];
          any_nan = true;
        } else if (std::isinf(v)) {
          ++inf[c];
          any_inf = true;
        } else if (ok) {
          lo[c] = std::min(lo[c], v);
          hi[c] = std::max(hi[c], v);
        }
      }
      nan_pixels += any_nan;
      inf_pixels += any_inf;
    }
  }
  const int64_t count = static_cast<int64_t>(values.rows) * values.cols;
  json per_channel = json::array();
  double all_lo = std::numeric_limits<double>::infinity();
  double all_hi = -all_lo;
  for (int c = 0; c < channels; ++c) {
    per_channel.push_back(
        {{"name",
          c < static_cast<int>(channel_names.size()) ? channel_names[c]
                                                     : std::to_string(c)},
         {"min", NumberOrNull(lo[c])},
         {"max", NumberOrNull(hi[c])},
         {"nan", nan[c]},
         {"inf", inf[c]}});
    all_lo = std::min(all_lo, lo[c]);
    all_hi = std::max(all_hi, hi[c]);
  }
  return {{"count", count},
          {"valid", valid_count},
          {"invalid", count - valid_count},
          {"nan", nan_pixels},
          {"inf", inf_pixels},
          {"min", NumberOrNull(all_lo)},
          {"max", NumberOrNull(all_hi)},
          {"channel_stats", per_channel}};
}

json RasterInfo(const std::string& kind,
                const cv::Mat& values,
                const cv::Mat& valid,
                const std::string& dtype,
                const std::vector<std::string>& channel_names) {
  return {{"kind", kind},
          {"width", values.cols},
          {"height", values.rows},
          {"channels", values.channels()},
          {"dtype", dtype},
          {"stats", RasterStats(values, valid, channel_names)}};
}

json FlowInfo(const FlowField& flow, const std::string& dtype) {
  return RasterInfo("flow", flow.flow, flow.valid, dtype, {"u", "v"});
}

json ScalarInfo(const std::string& kind,
                const ScalarField& field,
                const Uint16Encoding& encoding) {
  json j = RasterInfo(kind, field.values, field.valid, "uint16", {"value"});
  j["scale"] = encoding.scale;
  j["unit"] = encoding.unit;
  j["invalid_raw"] = encoding.invalid_raw;
  return j;
}

std::vector<std::string> ImageChannelNames(int channels) {
  switch (channels) {
    case 1:
      return {"gray"};
    case 2:
      return {"gray", "alpha"};
    case 3:
      return {"b", "g", "r"};
    default:
      return {"b", "g", "r", "a"};
  }
}

std::string CvDepthName(int depth) {
  switch (depth) {
    case CV_8U:
      return "uint8";
    case CV_16U:
      return "uint16";
    case CV_32F:
      return "float32";
    case CV_64F:
      return "float64";
    default:
      return "other";
  }
}

json ArrayStats(const Array& array) {
  const int64_t n = array.NumElements();
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  int64_t nan = 0, inf = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double v = array.GetAsDouble(i);
    if (std::isnan(v)) {
      ++nan;
    } else if (std::isinf(v)) {
      ++inf;
    } else {
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  }
  return {{"count", n},
          {"valid", n - nan - inf},
          {"invalid", nan + inf},
          {"nan", nan},
          {"inf", inf},
          {"min", NumberOrNull(lo)},
          {"max", NumberOrNull(hi)}};
}

json ArrayInfo(const Array& array) {
  json j = {{"kind", "array"},
            {"shape", array.shape},
            {"dtype", std::string(DTypeName(array.dtype))},
            {"stats", ArrayStats(array)}};
  if (array.shape.size() == 2 || array.shape.size() == 3) {
    j["height"] = array.shape[0];
    j["width"] = array.shape[1];
    j["channels"] = array.shape.size() == 3 ? array.shape[2] : 1;
  }
  return j;
}

json PinholeJson(const std::string& name, const PinholeCamera& c) {
  return {{"name", name},
          {"model", "pinhole"},
          {"width", c.width},
          {"height", c.height},
          {"fx", c.fx},
          {"fy", c.fy},
          {"cx", c.cx},
          {"cy", c.cy}};
}

// ---------------------------------------------------------------- probes

int ProbeFlo(ByteSpan head, const fs::path& path) {
  if (!HasFloTag(head)) return 0;
  const std::string ext = path.extension().string();
  return ext == ".dpt" || ext == ".cam" ? 0 : 2;
}
int ProbeDpt(ByteSpan head, const fs::path& path) {
  return HasFloTag(head) && path.extension() == ".dpt" ? 3 : 0;
}
int ProbeCam(ByteSpan head, const fs::path& path) {
  return HasFloTag(head) && path.extension() == ".cam" ? 3 : 0;
}
int ProbePfm(ByteSpan head, const fs::path&) {
  return (StartsWith(head, "PF") || StartsWith(head, "Pf")) &&
                 head.size() > 2 && std::isspace(head[2])
             ? 2
             : 0;
}
int ProbeNpy(ByteSpan head, const fs::path&) {
  return StartsWith(head, "\x93NUMPY") ? 2 : 0;
}
int ProbeHdf5(ByteSpan head, const fs::path&) {
  return HasHdf5Signature(head) ? 2 : 0;
}
int ProbeImage(ByteSpan head, const fs::path& path) {
  try {
    DetectImageCodec(head, path);
    return 1;
  } catch (const FileError&) {
    return 0;
  }
}
int ProbeKittiFlow(ByteSpan head, const fs::path&) {
  return IsPng16(head, 3) ? 2 : 0;
}
int ProbeVkitti2Flow(ByteSpan head, const fs::path& path) {
  return IsPng16(head, 3) &&
                 (Contains(path, "forwardFlow") ||
                  Contains(path, "backwardFlow") || Contains(path, "vkitti"))
             ? 3
             : 0;
}
int ProbeKubricFlow(ByteSpan head, const fs::path& path) {
  const std::string f = FileName(path);
  return IsPng16(head, 3) && (f.rfind("forward_flow_", 0) == 0 ||
                              f.rfind("backward_flow_", 0) == 0)
             ? 3
             : 0;
}
int ProbeKittiDisparity(ByteSpan head, const fs::path&) {
  return IsPng16(head, 1) ? 2 : 0;
}
int ProbeCreStereo(ByteSpan head, const fs::path& path) {
  return IsPng16(head, 1) && EndsWith(FileName(path), ".disp.png") ? 3 : 0;
}
int ProbeFallingThingsDepth(ByteSpan head, const fs::path& path) {
  return IsPng16(head, 1) && EndsWith(FileName(path), ".depth.png") ? 3 : 0;
}
int ProbeVkitti2Depth(ByteSpan head, const fs::path& path) {
  const std::string f = FileName(path);
  return IsPng16(head, 1) && f.rfind("depth_", 0) == 0 &&
                 (Contains(path, "vkitti") || Contains(path, "Camera_"))
             ? 3
             : 0;
}
bool IsDynamicReplica(const fs::path& path) {
  return Contains(path, "dynamic_replica") ||
         Contains(path, "dynamic-replica") || Contains(path, "DynamicReplica");
}
int ProbeDrDepth(ByteSpan head, const fs::path& path) {
  return IsPng16(head, 1) && IsDynamicReplica(path) && Contains(path, "depth")
             ? 4
             : 0;
}
int ProbeDrFlow(ByteSpan head, const fs::path& path) {
  return IsPng16(head, 1) && IsDynamicReplica(path) && Contains(path, "flow")
             ? 4
             : 0;
}
int ProbeSintelDisparity(ByteSpan head, const fs::path& path) {
  const auto h = PngHeaderFromHead(head);
  return h && h->bit_depth == 8 && h->channels == 3 &&
                 Contains(path, "disparities")
             ? 3
             : 0;
}
int ProbeExr(ByteSpan head, const fs::path&) {
  return StartsWith(head, "\x76\x2f\x31\x01") ? 2 : 0;
}
int ProbeMiddleburyCalib(ByteSpan head, const fs::path& path) {
  return FileName(path) == "calib.txt" && StartsWith(head, "cam0=") ? 3 : 0;
}
int ProbeTartanAirPose(ByteSpan, const fs::path& path) {
  const std::string f = FileName(path);
  return f == "pose_left.txt" || f == "pose_right.txt" ? 3 : 0;
}
int ProbeVkitti2Intrinsic(ByteSpan head, const fs::path& path) {
  return FileName(path) == "intrinsic.txt" && StartsWith(head, "frame") ? 3 : 0;
}
int ProbeVkitti2Extrinsic(ByteSpan head, const fs::path& path) {
  return FileName(path) == "extrinsic.txt" && StartsWith(head, "frame") ? 3 : 0;
}
int ProbeHypersimCameras(ByteSpan head, const fs::path& path) {
  return path.extension() == ".csv" && StartsWith(head, "scene_name,") ? 3 : 0;
}
int ProbeHypersimScene(ByteSpan head, const fs::path& path) {
  return path.extension() == ".csv" && StartsWith(head, "parameter_name,") ? 3
                                                                           : 0;
}
int ProbeFallingThingsCameras(ByteSpan, const fs::path& path) {
  return FileName(path) == "_camera_settings.json" ? 3 : 0;
}
int ProbeKubricRanges(ByteSpan, const fs::path& path) {
  return FileName(path) == "data_ranges.json" ? 3 : 0;
}

int ProbeColmap(const fs::path& path, std::string_view stem) {
  const std::string f = FileName(path);
  return f == std::string(stem) + ".txt" || f == std::string(stem) + ".bin" ? 3
                                                                            : 0;
}
int ProbeColmapCameras(ByteSpan, const fs::path& path) {
  return ProbeColmap(path, "cameras");
}
int ProbeColmapImages(ByteSpan, const fs::path& path) {
  return ProbeColmap(path, "images");
}
int ProbeColmapPoints(ByteSpan, const fs::path& path) {
  return ProbeColmap(path, "points3D");
}

// ---------------------------------------------------------------- infos

json InfoColmapCameras(const fs::path& path) {
  json cameras = json::array();
  for (const ColmapCamera& c : ReadColmapCameras(path)) {
    json j = {
        {"camera_id", c.camera_id},
        {"model", c.model},
        {"width", c.width},
        {"height", c.height},
        {"params", c.params},
        {"pixel_centre", "half (COLMAP); pinhole below in integer centres"}};
    if (const auto p = c.ToPinhole()) j["pinhole"] = PinholeJson("pinhole", *p);
    cameras.push_back(j);
  }
  return {{"kind", "camera"}, {"count", cameras.size()}, {"cameras", cameras}};
}
json InfoColmapImages(const fs::path& path) {
  json poses = json::array();
  for (const ColmapImage& im : ReadColmapImages(path)) {
    poses.push_back(
        {{"image_id", im.image_id},
         {"name", im.name},
         {"camera_id", im.camera_id},
         {"qvec_wxyz",
          {im.qvec_wxyz[0], im.qvec_wxyz[1], im.qvec_wxyz[2], im.qvec_wxyz[3]}},
         {"tvec", {im.tvec[0], im.tvec[1], im.tvec[2]}},
         {"num_points2D", im.points2D.size()}});
  }
  return {{"kind", "pose"},
          {"count", poses.size()},
          {"convention", "cam_from_world, OpenCV axes, quaternion wxyz"},
          {"poses", poses}};
}
json InfoColmapPoints(const fs::path& path) {
  const auto points = ReadColmapPoints3D(path);
  double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  uint64_t track = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      lo[k] = i == 0 ? points[i].xyz[k] : std::min(lo[k], points[i].xyz[k]);
      hi[k] = i == 0 ? points[i].xyz[k] : std::max(hi[k], points[i].xyz[k]);
    }
    track += points[i].track.size();
  }
  return {{"kind", "points"},
          {"count", points.size()},
          {"mean_track_length",
           points.empty() ? 0.0 : double(track) / points.size()},
          {"xyz_min", {lo[0], lo[1], lo[2]}},
          {"xyz_max", {hi[0], hi[1], hi[2]}}};
}

json InfoFlo(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  FlowField flow = ReadFlo(bytes, path);
  json j = FlowInfo(flow, "float32");
  // NaN / Inf counts come from the stored values (the reader zeroes them).
  int64_t nan = 0, inf = 0;
  for (size_t i = 12; i + 8 <= bytes.size(); i += 8) {
    float u, v;
    std::memcpy(&u, bytes.data() + i, 4);
    std::memcpy(&v, bytes.data() + i + 4, 4);
    nan += std::isnan(u) || std::isnan(v);
    inf += !std::isnan(u) && !std::isnan(v) && (std::isinf(u) || std::isinf(v));
  }
  j["stats"]["nan"] = nan;
  j["stats"]["inf"] = inf;
  j["validity_rule"] = "unknown where |u| > 1e9 or |v| > 1e9 or NaN";
  return j;
}

json InfoPfm(const fs::path& path) {
  const PfmImage image = ReadPfm(path);
  cv::Mat valid(image.data.size(), CV_8UC1);
  for (int y = 0; y < image.data.rows; ++y) {
    const float* row = image.data.ptr<float>(y);
    for (int x = 0; x < image.data.cols; ++x) {
      bool ok = true;
      for (int c = 0; c < image.data.channels(); ++c) {
        ok = ok && std::isfinite(row[x * image.data.channels() + c]);
      }
      valid.at<uint8_t>(y, x) = ok ? kValid : kInvalid;
    }
  }
  const bool three = image.data.channels() == 3;
  json j = RasterInfo(three ? "flow" : "scalar",
                      image.data,
                      valid,
                      "float32",
                      three ? std::vector<std::string>{"u", "v", "third"}
                            : std::vector<std::string>{"value"});
  j["header"] = {
      {"magic", three ? "PF" : "Pf"},
      {"scale", image.header.scale},
      {"byte_order",
       image.header.byte_order == PfmByteOrder::kLittleEndian ? "little"
                                                              : "big"}};
  j["validity_rule"] = "invalid where any channel is NaN or Inf";
  return j;
}

json InfoNpy(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  const NpyHeader h = ReadNpyHeader(bytes, path);
  json j = ArrayInfo(ReadNpy(bytes, path));
  j["header"] = {
      {"version",
       std::to_string(h.major_version) + "." + std::to_string(h.minor_version)},
      {"descr", h.descr},
      {"fortran_order", h.fortran_order}};
  return j;
}

json InfoHdf5(const fs::path& path) {
  json datasets = json::array();
  const std::vector<std::string> names = ListHdf5Datasets(path);
  for (size_t i = 0; i < names.size() && i < 64; ++i) {
    json d = ArrayInfo(ReadHdf5Dataset(path, names[i]));
    d["name"] = names[i];
    datasets.push_back(d);
  }
  json j = {{"kind", "hdf5"}, {"datasets", datasets}};
  if (datasets.size() == 1) {
    for (const char* key :
         {"shape", "dtype", "stats", "width", "height", "channels"}) {
      if (datasets[0].contains(key)) j[key] = datasets[0][key];
    }
  }
  return j;
}

json InfoImage(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  const ImageHeader h = CheckImage(bytes, path);
  const cv::Mat image = DecodeImage(bytes, path, -1);
  json j = RasterInfo("image",
                      image,
                      cv::Mat(),
                      CvDepthName(image.depth()),
                      ImageChannelNames(image.channels()));
  j["codec"] = std::string(ImageCodecName(h.codec));
  j["stored_channels"] = h.channels;
  j["bit_depth"] = h.bit_depth;
  j["channel_order"] = image.channels() >= 3 ? "BGR (OpenCV)" : "gray";
  return j;
}

json InfoKittiFlow(const fs::path& path) {
  json j = FlowInfo(ReadKittiFlowPng(path), "uint16");
  j["validity_rule"] = "valid where B != 0";
  return j;
}
json InfoVkitti2Flow(const fs::path& path) {
  json j = FlowInfo(ReadVkitti2FlowPng(path), "uint16");
  j["validity_rule"] = "invalid where B == 0";
  return j;
}
json InfoKubricFlow(const fs::path& path) {
  CheckRegularFile(path);
  const fs::path ranges_path = path.parent_path() / "data_ranges.json";
  const auto ranges = ReadKubricDataRanges(ranges_path);
  const std::string key = FileName(path).rfind("backward_flow_", 0) == 0
                              ? "backward_flow"
                              : "forward_flow";
  const auto it = ranges.find(key);
  if (it == ranges.end()) {
    throw FileError(ranges_path, "no '" + key + "' range");
  }
  json j = FlowInfo(ReadKubricFlowPng(path, it->second), "uint16");
  j["range"] = {{"min", it->second.min}, {"max", it->second.max}};
  return j;
}
json InfoKittiDisparity(const fs::path& path) {
  return ScalarInfo("disparity",
                    ReadScaledPng(path, kKittiDisparityEncoding),
                    kKittiDisparityEncoding);
}
json InfoCreStereo(const fs::path& path) {
  return ScalarInfo("disparity",
                    ReadScaledPng(path, kCreStereoDisparityEncoding),
                    kCreStereoDisparityEncoding);
}
json InfoFallingThingsDepth(const fs::path& path) {
  return ScalarInfo("depth",
                    ReadScaledPng(path, kFallingThingsDepthEncoding),
                    kFallingThingsDepthEncoding);
}
json InfoVkitti2Depth(const fs::path& path) {
  return ScalarInfo("depth",
                    ReadScaledPng(path, kVkitti2DepthEncoding),
                    kVkitti2DepthEncoding);
}
json InfoDrDepth(const fs::path& path) {
  const cv::Mat depth = ReadDynamicReplicaDepthPng(path);
  return RasterInfo("depth", depth, cv::Mat(), "float16", {"depth"});
}
json InfoDrFlow(const fs::path& path) {
  return FlowInfo(ReadDynamicReplicaFlowPng(path), "float16");
}
json InfoSintelDisparity(const fs::path& path) {
  json j = RasterInfo("disparity",
                      ReadSintelDisparityPng(path).values,
                      cv::Mat(),
                      "uint8",
                      {"disparity"});
  j["encoding"] = "d = 4 R + G / 64 + B / 16384";
  return j;
}
json InfoExr(const fs::path& path) {
  const ExrImage image = ReadExr(path);
  json channels = json::array();
  for (const ExrChannel& c : image.channels) {
    json stats = RasterStats(c.values, cv::Mat(), {c.name});
    stats.erase("channel_stats");
    channels.push_back({{"name", c.name},
                        {"dtype",
                         c.type == ExrPixelType::kHalf    ? "float16"
                         : c.type == ExrPixelType::kFloat ? "float32"
                                                          : "uint32"},
                        {"stats", stats}});
  }
  return {{"kind", "image"},
          {"width", image.width},
          {"height", image.height},
          {"channels", image.channels.size()},
          {"exr_channels", channels}};
}
json InfoDpt(const fs::path& path) {
  const cv::Mat depth = ReadSintelDepth(path);
  return RasterInfo("depth", depth, cv::Mat(), "float32", {"depth"});
}
json InfoCam(const fs::path& path) {
  const SintelCamera cam = ReadSintelCamera(path);
  return {
      {"kind", "camera"},
      {"cameras",
       json::array({{{"name", "camera"},
                     {"K", MatrixJson(cam.K)},
                     {"cam_from_world", MatrixJson(cam.cam_from_world)}}})}};
}
json InfoMiddleburyCalib(const fs::path& path) {
  const MiddleburyCalib c = ReadMiddleburyCalib(path);
  json cameras = json::array();
  for (int i = 0; i < 2; ++i) {
    const Matrix3d& K = i == 0 ? c.cam0 : c.cam1;
    cameras.push_back({{"name", i == 0 ? "cam0" : "cam1"},
                       {"K", MatrixJson(K)},
                       {"width", c.width},
                       {"height", c.height}});
  }
  json j = {{"kind", "camera"},
            {"cameras", cameras},
            {"doffs", c.doffs},
            {"baseline_mm", c.baseline},
            {"width", c.width},
            {"height", c.height},
            {"entries", c.entries}};
  if (c.ndisp) j["ndisp"] = *c.ndisp;
  return j;
}
json InfoTartanAirPose(const fs::path& path) {
  const auto poses = ReadTartanAirPoses(path);
  json list = json::array();
  for (const TartanAirPose& p : poses) {
    list.push_back(
        {{"position", {p.position.x(), p.position.y(), p.position.z()}},
         {"quaternion_xyzw",
          {p.quaternion_xyzw[0],
           p.quaternion_xyzw[1],
           p.quaternion_xyzw[2],
           p.quaternion_xyzw[3]}}});
  }
  return {{"kind", "pose"},
          {"count", poses.size()},
          {"convention", "world_from_cam, NED axes, quaternion xyzw"},
          {"poses", list}};
}
json InfoVkitti2Intrinsic(const fs::path& path) {
  json cameras = json::array();
  for (const Vkitti2Intrinsics& r : ReadVkitti2Intrinsics(path)) {
    cameras.push_back({{"frame", r.frame},
                       {"camera", r.camera},
                       {"fx", r.fx},
                       {"fy", r.fy},
                       {"cx", r.cx},
                       {"cy", r.cy}});
  }
  return {{"kind", "camera"}, {"count", cameras.size()}, {"cameras", cameras}};
}
json InfoVkitti2Extrinsic(const fs::path& path) {
  json poses = json::array();
  for (const Vkitti2Extrinsics& r : ReadVkitti2Extrinsics(path)) {
    poses.push_back({{"frame", r.frame},
                     {"camera", r.camera},
                     {"matrix", MatrixJson(r.matrix)}});
  }
  return {{"kind", "pose"}, {"count", poses.size()}, {"poses", poses}};
}
json InfoHypersimCameras(const fs::path& path) {
  json cameras = json::array();
  for (const auto& [scene, c] : ReadHypersimCameraParameters(path)) {
    cameras.push_back({{"name", scene},
                       {"model", "hypersim_projective"},
                       {"width", c.width},
                       {"height", c.height},
                       {"meters_scale", c.meters_scale},
                       {"M_cam_from_uv", MatrixJson(c.cam_from_uv)},
                       {"M_proj", MatrixJson(c.proj)}});
  }
  return {{"kind", "camera"}, {"count", cameras.size()}, {"cameras", cameras}};
}
json InfoHypersimScene(const fs::path& path) {
  return {{"kind", "table"}, {"parameters", ReadHypersimSceneMetadata(path)}};
}
json InfoFallingThingsCameras(const fs::path& path) {
  json cameras = json::array();
  for (const FallingThingsCamera& c : ReadFallingThingsCameraSettings(path)) {
    cameras.push_back(PinholeJson(c.name, c.camera));
  }
  return {{"kind", "camera"}, {"cameras", cameras}};
}
json InfoKubricRanges(const fs::path& path) {
  json ranges = json::object();
  for (const auto& [key, r] : ReadKubricDataRanges(path)) {
    ranges[key] = {{"min", r.min}, {"max", r.max}};
  }
  return {{"kind", "table"}, {"ranges", ranges}};
}

}  // namespace

const std::vector<FormatEntry>& FormatRegistry() {
  static const std::vector<FormatEntry> registry = {
      {"flo",
       {".flo"},
       "Middlebury .flo optical flow (float32 u, v)",
       ProbeFlo,
       InfoFlo},
      {"pfm",
       {".pfm"},
       "Portable float map, 1 or 3 channels, bottom-up rows",
       ProbePfm,
       InfoPfm},
      {"npy", {".npy"}, "NumPy array, format 1.0-3.0", ProbeNpy, InfoNpy},
      {"hdf5",
       {".hdf5", ".h5", ".flo5", ".dsp5"},
       "HDF5 numeric datasets",
       ProbeHdf5,
       InfoHdf5},
      {"kitti_flow_png",
       {".png"},
       "KITTI 16-bit flow PNG (R=u, G=v, B=valid)",
       ProbeKittiFlow,
       InfoKittiFlow},
      {"vkitti2_flow_png",
       {".png"},
       "Virtual KITTI 2 normalised 16-bit flow PNG",
       ProbeVkitti2Flow,
       InfoVkitti2Flow},
      {"kubric_flow_png",
       {".png"},
       "Kubric 16-bit flow PNG with data_ranges.json",
       ProbeKubricFlow,
       InfoKubricFlow},
      {"kitti_disparity_png",
       {".png"},
       "KITTI 16-bit disparity PNG (d = raw / 256)",
       ProbeKittiDisparity,
       InfoKittiDisparity},
      {"crestereo_disparity_png",
       {".png"},
       "CREStereo 16-bit disparity PNG (d = raw / 32)",
       ProbeCreStereo,
       InfoCreStereo},
      {"vkitti2_depth_png",
       {".png"},
       "Virtual KITTI 2 depth PNG (cm, 65535 = sky)",
       ProbeVkitti2Depth,
       InfoVkitti2Depth},
      {"fallingthings_depth_png",
       {".png"},
       "FallingThings depth PNG (1e-4 m units)",
       ProbeFallingThingsDepth,
       InfoFallingThingsDepth},
      {"dynamic_replica_depth_png",
       {".png"},
       "Dynamic Replica float16-in-uint16 depth PNG",
       ProbeDrDepth,
       InfoDrDepth},
      {"dynamic_replica_flow_png",
       {".png"},
       "Dynamic Replica float16-in-uint16 flow PNG (2W wide)",
       ProbeDrFlow,
       InfoDrFlow},
      {"sintel_disparity_png",
       {".png"},
       "MPI Sintel stereo disparity PNG (4R + G/64 + B/16384)",
       ProbeSintelDisparity,
       InfoSintelDisparity},
      {"exr",
       {".exr"},
       "OpenEXR image (half / float / uint channels)",
       ProbeExr,
       InfoExr},
      {"image",
       {".png", ".jpg", ".jpeg", ".ppm", ".pgm", ".webp"},
       "PNG / JPEG / PPM / WebP image",
       ProbeImage,
       InfoImage},
      {"sintel_dpt", {".dpt"}, "MPI Sintel depth (.dpt)", ProbeDpt, InfoDpt},
      {"sintel_cam", {".cam"}, "MPI Sintel camera (.cam)", ProbeCam, InfoCam},
      {"middlebury_calib",
       {".txt"},
       "Middlebury / ETH3D calib.txt",
       ProbeMiddleburyCalib,
       InfoMiddleburyCalib},
      {"tartanair_pose",
       {".txt"},
       "TartanAir pose_left.txt / pose_right.txt",
       ProbeTartanAirPose,
       InfoTartanAirPose},
      {"vkitti2_intrinsic",
       {".txt"},
       "Virtual KITTI 2 intrinsic.txt",
       ProbeVkitti2Intrinsic,
       InfoVkitti2Intrinsic},
      {"vkitti2_extrinsic",
       {".txt"},
       "Virtual KITTI 2 extrinsic.txt",
       ProbeVkitti2Extrinsic,
       InfoVkitti2Extrinsic},
      {"hypersim_camera_parameters",
       {".csv"},
       "Hypersim metadata_camera_parameters.csv",
       ProbeHypersimCameras,
       InfoHypersimCameras},
      {"hypersim_scene_metadata",
       {".csv"},
       "Hypersim metadata_scene.csv",
       ProbeHypersimScene,
       InfoHypersimScene},
      {"fallingthings_camera_settings",
       {".json"},
       "FallingThings _camera_settings.json",
       ProbeFallingThingsCameras,
       InfoFallingThingsCameras},
      {"kubric_data_ranges",
       {".json"},
       "Kubric data_ranges.json",
       ProbeKubricRanges,
       InfoKubricRanges},
      {"colmap_cameras",
       {".txt", ".bin"},
       "COLMAP cameras.txt / cameras.bin",
       ProbeColmapCameras,
       InfoColmapCameras},
      {"colmap_images",
       {".txt", ".bin"},
       "COLMAP images.txt / images.bin",
       ProbeColmapImages,
       InfoColmapImages},
      {"colmap_points3d",
       {".txt", ".bin"},
       "COLMAP points3D.txt / points3D.bin",
       ProbeColmapPoints,
       InfoColmapPoints},
  };
  return registry;
}

const FormatEntry* FindFormat(std::string_view name) {
  for (const FormatEntry& e : FormatRegistry()) {
    if (e.name == name) return &e;
  }
  return nullptr;
}

std::string FormatNames() {
  std::string names;
  for (const FormatEntry& e : FormatRegistry()) {
    if (!names.empty()) names += ", ";
    names += e.name;
  }
  return names;
}

const FormatEntry& DetectFormat(const fs::path& path) {
  CheckRegularFile(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw FileError(path, "cannot open for reading");
  Bytes head(4096);
  in.read(reinterpret_cast<char*>(head.data()),
          static_cast<std::streamsize>(head.size()));
  head.resize(static_cast<size_t>(in.gcount()));
  if (head.empty()) throw FileError(path, "empty file");
  const FormatEntry* best = nullptr;
  int best_score = 0;
  for (const FormatEntry& e : FormatRegistry()) {
    const int score = e.probe(head, path);
    if (score > best_score) {
      best = &e;
      best_score = score;
    }
  }
  if (best == nullptr) {
    throw FileError(
        path,
        "unrecognised file format (known formats: " + FormatNames() + ")");
  }
  return *best;
}

}  // namespace panconvert
