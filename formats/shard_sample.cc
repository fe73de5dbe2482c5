#include "formats/shard_sample.h"

#include "core/sha256.h"
#include "formats/array.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "formats/npy.h"
#include "formats/png16.h"

#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstring>

namespace panconvert {
namespace fs = std::filesystem;

namespace {

std::string_view FlowMemberExt(FlowCodec codec) {
  return codec == FlowCodec::kNpy ? "flow.npy" : "flow.png";
}

// Whether any pixel of a row breaks the sample rules (mask 0/255, finite
// flow, (0, 0) where invalid), on the bit patterns and without branches so
// that it vectorises: the common all-good row costs one fast pass.
// (64-bit compares need AVX2 to vectorise: cloned like the core kernels.)
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
__attribute__((target_clones("avx512f", "avx2", "default")))
#endif
bool RowBreaksFlowRules(const uint64_t* uv_bits, const uint8_t* valid, int n) {
  // One pixel = u in the low half, v in the high half (little endian).
  constexpr uint64_t kExponent = 0x7f8000007f800000u;   // inf/NaN: all ones
  constexpr uint64_t kMagnitude = 0x7fffffff7fffffffu;  // 0 for +0 and -0
  uint64_t bad = 0;
  for (int x = 0; x < n; ++x) {
    const uint64_t uv = uv_bits[x];
    const uint64_t m = valid[x];
    const uint64_t exponent = uv & kExponent;
    bad |= static_cast<uint64_t>(m != kValid) &
           static_cast<uint64_t>(m != kInvalid);
    bad |= static_cast<uint64_t>((exponent & 0xffffffffu) == 0x7f800000u) |
           static_cast<uint64_t>((exponent >> 32) == 0x7f800000u);
    bad |= static_cast<uint64_t>(m == kInvalid) &
           static_cast<uint64_t>((uv & kMagnitude) != 0);
  }
  return bad != 0;
}

void CheckFlowField(const Sample& sample) {
  const FlowField& f = sample.flow;
  if (f.flow.empty() || f.flow.type() != CV_32FC2) {
    throw SampleError("sample '" + sample.key +
                      "': flow must be a non-empty CV_32FC2 Mat");
  }
  if (f.valid.empty() || f.valid.type() != CV_8UC1 ||
      f.valid.size() != f.flow.size()) {
    throw SampleError("sample '" + sample.key +
                      "': valid must be CV_8UC1 with the flow's size");
  }
  for (int y = 0; y < f.flow.rows; ++y) {
    const cv::Vec2f* uv = f.flow.ptr<cv::Vec2f>(y);
    const uint8_t* valid = f.valid.ptr<uint8_t>(y);
    if (!RowBreaksFlowRules(f.flow.ptr<uint64_t>(y), valid, f.flow.cols)) {
      continue;
    }
    // Find the first offending pixel for the message.
    for (int x = 0; x < f.flow.cols; ++x) {
      if (valid[x] != kValid && valid[x] != kInvalid) {
        throw SampleError("sample '" + sample.key + "': valid mask holds " +
                          std::to_string(valid[x]) + " at (" +
                          std::to_string(x) + ", " + std::to_string(y) +
                          "), expected 0 or 255");
      }
      if (!std::isfinite(uv[x][0]) || !std::isfinite(uv[x][1])) {
        throw SampleError("sample '" + sample.key + "': non-finite flow at (" +
                          std::to_string(x) + ", " + std::to_string(y) + ")");
      }
      if (valid[x] == kInvalid && (uv[x][0] != 0.0f || uv[x][1] != 0.0f)) {
        throw SampleError("sample '" + sample.key + "': invalid pixel (" +
                          std::to_string(x) + ", " + std::to_string(y) +
                          ") holds non-zero flow");
      }
    }
  }
}

void CheckSampleImage(const Sample& sample,
                      const Bytes& bytes,
                      const std::string& ext,
                      const char* which,
                      bool check_size) {
  const std::string what = "sample '" + sample.key + "' " + which;
  const std::string actual = ImageExtension(bytes, what);
  if (actual != ext) {
    throw SampleError(what + ": extension '" + ext + "' but the bytes are " +
                      actual);
  }
  if (!check_size) return;
  ImageHeader header;
  try {
    // The reader checked the whole file (CRCs included) when it read it.
    header = ReadCheckedImageHeader(bytes, which);
  } catch (const FileError& e) {
    throw SampleError(what + ": " + e.reason());
  }
  if (header.width != sample.flow.flow.cols ||
      header.height != sample.flow.flow.rows) {
    throw SampleError(what + " is " + std::to_string(header.width) + "x" +
                      std::to_string(header.height) + " but the flow is " +
                      std::to_string(sample.flow.flow.cols) + "x" +
                      std::to_string(sample.flow.flow.rows));
  }
}

// Header and rows appended into one buffer: one pass over the flow (an Array
// first cost a zero fill and two copies of 4 - 6 MB per sample).
// The .npy member of a continuous CV_32FC2 field: the header, then the
// field's own buffer (C order, little-endian float32, as the header says).
ShardMember FlowNpyMember(std::string name, const cv::Mat& continuous_flow) {
  return {std::move(name),
          EncodeNpyHeader(DType::kFloat32,
                          {continuous_flow.rows, continuous_flow.cols, 2}),
          continuous_flow};
}

}  // namespace

std::string_view FlowCodecName(FlowCodec codec) {
  return codec == FlowCodec::kNpy ? "npy" : "kitti16";
}

FlowCodec ParseFlowCodec(std::string_view name) {
  if (name == "npy") return FlowCodec::kNpy;
  if (name == "kitti16") return FlowCodec::kKitti16;
  throw std::invalid_argument("unknown flow codec '" + std::string(name) +
                              "' (expected npy or kitti16)");
}

bool IsValidSampleKey(std::string_view key) {
  if (key.empty() || key.size() > kMaxSampleKeyLength) return false;
  for (char c : key) {
    if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_'))
      return false;
  }
  return true;
}

std::string MakeSampleKey(std::string_view text) {
  std::string key;
  key.reserve(text.size());
  for (char c : text) {
    if (c >= 'A' && c <= 'Z') {
      key.push_back(static_cast<char>(c - 'A' + 'a'));
    } else if ((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_') {
      key.push_back(c);
    } else {
      key.push_back('_');
    }
  }
  if (key.empty()) key = "_";
  if (key.size() > kMaxSampleKeyLength) {
    key = key.substr(0, kMaxSampleKeyLength - 17) + "_" +
          Sha256Hex(text).substr(0, 16);
  }
  return key;
}

std::string ImageExtension(ByteSpan bytes, const std::string& what) {
  ImageCodec codec;
  try {
    codec = DetectImageCodec(bytes, what);
  } catch (const FileError& e) {
    throw SampleError(what + ": " + e.reason());
  }
  if (codec == ImageCodec::kPng) return "png";
  if (codec == ImageCodec::kJpeg) return "jpg";
  if (codec == ImageCodec::kPnm && bytes[1] == '6') {
    try {
      CheckStorablePpm(bytes, what);
    } catch (const FileError& e) {
      throw SampleError(what + ": " + e.reason());
    }
    return "ppm";
  }
  throw SampleError(
      what + ": only PNG, JPEG and binary PPM bytes can be stored (got " +
      std::string(ImageCodecName(codec)) + "; encode it to PNG)");
}

std::vector<std::string> SampleMemberNames(const Sample& sample,
                                           FlowCodec codec) {
  std::vector<std::string> names = {
      sample.key + ".img0." + sample.image0_ext,
      sample.key + ".img1." + sample.image1_ext,
      sample.key + "." + std::string(FlowMemberExt(codec))};
  if (codec == FlowCodec::kNpy) names.push_back(sample.key + ".valid.png");
  names.push_back(sample.key + ".json");
  return names;
}

void CheckSampleForShard(const Sample& sample) {
  if (!IsValidSampleKey(sample.key)) {
    throw SampleError(
        "sample key '" + sample.key +
        "' is not 1-90 characters of [a-z0-9_] (use MakeSampleKey)");
  }
  if (!sample.meta.is_object()) {
    throw SampleError("sample '" + sample.key +
                      "': meta must be a JSON object");
  }
  if (sample.meta.contains("key") && sample.meta["key"] != sample.key) {
    throw SampleError("sample '" + sample.key + "': meta.key is " +
                      sample.meta["key"].dump());
  }
  CheckFlowField(sample);
  CheckSampleImage(sample, sample.image0, sample.image0_ext, "img0", true);
  CheckSampleImage(sample, sample.image1, sample.image1_ext, "img1", false);
}

namespace {

// image0/image1: the sample's image bytes, copied or moved by the caller
// (the checks below read them from `sample` before they move).
// `flow` is the sample's field when it may be shared (continuous, and the
// caller gives the sample up), else a continuous copy of it.
std::vector<ShardMember> EncodeMembers(const Sample& sample,
                                       FlowCodec codec,
                                       Bytes& image0,
                                       Bytes& image1,
                                       bool share_flow) {
  CheckSampleForShard(sample);
  const std::vector<std::string> names = SampleMemberNames(sample, codec);
  std::vector<ShardMember> members;
  members.reserve(names.size());
  members.push_back({names[0], std::move(image0)});
  members.push_back({names[1], std::move(image1)});
  if (codec == FlowCodec::kNpy) {
    const cv::Mat& flow = sample.flow.flow;
    members.push_back(FlowNpyMember(
        names[2], share_flow && flow.isContinuous() ? flow : flow.clone()));
    members.push_back({names[3], EncodeMaskPng(sample.flow.valid)});
  } else {
    members.push_back({names[2], EncodeKittiFlowPng(sample.flow)});
  }
  const std::string json =
      sample.meta.dump();  // compact; std::map: sorted keys
  members.push_back({names.back(), Bytes(json.begin(), json.end())});
  return members;
}

}  // namespace

std::vector<ShardMember> EncodeSampleMembers(const Sample& sample,
                                             FlowCodec codec) {
  Bytes image0 = sample.image0;
  Bytes image1 = sample.image1;
  // A copy of the field: the caller keeps the sample and may change it.
  return EncodeMembers(sample, codec, image0, image1, false);
}

std::vector<ShardMember> EncodeSampleMembers(Sample&& sample, FlowCodec codec) {
  return EncodeMembers(sample, codec, sample.image0, sample.image1, true);
}

Bytes ShardMember::Contents() const {
  Bytes out;
  out.reserve(size());
  out.insert(out.end(), data.begin(), data.end());
  const ByteSpan rest = tail_bytes();
  out.insert(out.end(), rest.begin(), rest.end());
  return out;
}

bool SplitMemberName(std::string_view name,
                     std::string* key,
                     std::string* ext) {
  const size_t dot = name.find('.');
  if (dot == std::string_view::npos || dot == 0) return false;
  *key = std::string(name.substr(0, dot));
  *ext = std::string(name.substr(dot + 1));
  return true;
}

FlowCodec DetectFlowCodec(const std::map<std::string, Bytes>& members) {
  return members.count("flow.png") && !members.count("flow.npy")
             ? FlowCodec::kKitti16
             : FlowCodec::kNpy;
}

Sample DecodeSampleMembers(const std::string& key,
                           const std::map<std::string, Bytes>& members,
                           const fs::path& shard) {
  auto fail = [&](const std::string& reason) -> void {
    throw FileError(shard, "sample '" + key + "': " + reason);
  };
  Sample sample;
  sample.key = key;
  for (const char* which : {"img0", "img1"}) {
    std::string ext;
    int found = 0;
    for (const char* candidate : kImageMemberExtensions) {
      if (members.count(std::string(which) + "." + candidate) > 0) {
        ext = candidate;
        ++found;
      }
    }
    if (found != 1)
      fail(found > 1 ? std::string("two ") + which + " members"
                     : std::string("no ") + which + " member");
    const Bytes& bytes = members.at(std::string(which) + "." + ext);
    (std::string(which) == "img0" ? sample.image0 : sample.image1) = bytes;
    (std::string(which) == "img0" ? sample.image0_ext : sample.image1_ext) =
        ext;
  }
  const auto json_it = members.find("json");
  if (json_it == members.end()) fail("no json member");
  try {
    sample.meta =
        nlohmann::json::parse(json_it->second.begin(), json_it->second.end());
  } catch (const nlohmann::json::exception& e) {
    fail(std::string("json member does not parse: ") + e.what());
  }
  if (!sample.meta.is_object()) fail("json member is not an object");

  if (DetectFlowCodec(members) == FlowCodec::kKitti16) {
    sample.flow = ReadKittiFlowPng(members.at("flow.png"),
                                   shard.string() + ":" + key + ".flow.png");
    // ReadKittiFlowPng yields 255/0 masks already; make sure of the contract.
    for (int y = 0; y < sample.flow.valid.rows; ++y) {
      uint8_t* v = sample.flow.valid.ptr<uint8_t>(y);
      cv::Vec2f* uv = sample.flow.flow.ptr<cv::Vec2f>(y);
      for (int x = 0; x < sample.flow.valid.cols; ++x) {
        v[x] = v[x] ? kValid : kInvalid;
        if (!v[x]) uv[x] = cv::Vec2f(0.0f, 0.0f);
      }
    }
    return sample;
  }
  const auto flow_it = members.find("flow.npy");
  const auto valid_it = members.find("valid.png");
  if (flow_it == members.end()) fail("no flow.npy or flow.png member");
  if (valid_it == members.end()) fail("no valid.png member");
  const std::string flow_name = shard.string() + ":" + key + ".flow.npy";
  const Array array = ReadNpy(flow_it->second, flow_name);
  if (array.dtype != DType::kFloat32 || array.shape.size() != 3 ||
      array.shape[2] != 2) {
    throw FileError(flow_name,
                    "expected float32 (H, W, 2), got " +
                        std::string(DTypeName(array.dtype)) + " " +
                        array.ShapeString());
  }
  CheckImageSize(flow_name, array.shape[1], array.shape[0], "flow");
  sample.flow.flow.create(static_cast<int>(array.shape[0]),
                          static_cast<int>(array.shape[1]),
                          CV_32FC2);
  std::memcpy(sample.flow.flow.data, array.data.data(), array.data.size());
  const std::string valid_name = shard.string() + ":" + key + ".valid.png";
  const cv::Mat valid =
      DecodeImage(valid_it->second, valid_name, cv::IMREAD_UNCHANGED);
  if (valid.type() != CV_8UC1 || valid.size() != sample.flow.flow.size()) {
    throw FileError(valid_name,
                    "expected an 8-bit gray PNG of the flow's size " +
                        std::to_string(sample.flow.flow.cols) + "x" +
                        std::to_string(sample.flow.flow.rows));
  }
  sample.flow.valid = valid;
  return sample;
}

}  // namespace panconvert
