#include "formats/png16.h"

#include "formats/flo.h"
#include "formats/half.h"
#include "formats/image.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace panconvert {

namespace fs = std::filesystem;

namespace {

uint16_t ToRaw(double value) {
  return static_cast<uint16_t>(std::clamp(std::lround(value), 0l, 65535l));
}

// values = raw * scale (in double, then float) where is_valid(raw), else 0.
// Branch-free, so that GCC vectorises it: the product is computed for every
// pixel and masked by bits (a select of floats stayed a branch: 8.5 % of a
// CREStereo conversion's CPU in scalar code). +0.0 where invalid, as before.
template <typename IsValid>
inline void ScaleRawRow(const uint16_t* __restrict src,
                        float* __restrict values,
                        uint8_t* __restrict valid,
                        int cols,
                        double scale,
                        IsValid is_valid) {
  for (int x = 0; x < cols; ++x) {
    const int raw = src[x];
    const uint32_t ok = is_valid(raw) ? 1u : 0u;
    const float value = static_cast<float>(raw * scale);
    uint32_t bits;
    std::memcpy(&bits, &value, sizeof(bits));
    bits &= 0u - ok;
    std::memcpy(values + x, &bits, sizeof(bits));
    static_assert(kValid == 255 && kInvalid == 0);
    valid[x] = static_cast<uint8_t>(0u - ok);
  }
}

// The PNG of a CV_32FC1 map whose pixels encode(value) maps to Pixel
// values of an image_type image: what the float-map encoders share
// (function names the encoder in the type error).
template <typename Pixel, typename Encode>
Bytes EncodeFloatMapPng(const cv::Mat& values,
                        const char* function,
                        int image_type,
                        Encode encode) {
  if (values.empty() || values.type() != CV_32FC1) {
    throw std::invalid_argument(std::string(function) + " needs CV_32FC1");
  }
  cv::Mat image(values.rows, values.cols, image_type);
  for (int y = 0; y < values.rows; ++y) {
    for (int x = 0; x < values.cols; ++x) {
      image.at<Pixel>(y, x) = encode(values.at<float>(y, x));
    }
  }
  return EncodePng(image);
}

// The flow of a 16-bit BGR flow PNG whose B channel is the valid flag (KITTI
// and Virtual KITTI 2, which differ only in how R and G encode u and v):
// decode(bgr) where B != 0, else 0 and invalid.
template <typename Decode>
FlowField FlaggedFlowFromImage(const cv::Mat& image, Decode decode) {
  FlowField out;
  out.flow.create(image.rows, image.cols, CV_32FC2);
  out.valid.create(image.rows, image.cols, CV_8UC1);
  for (int y = 0; y < image.rows; ++y) {
    const cv::Vec3w* src = image.ptr<cv::Vec3w>(y);
    cv::Vec2f* flow = out.flow.ptr<cv::Vec2f>(y);
    uint8_t* valid = out.valid.ptr<uint8_t>(y);
    for (int x = 0; x < image.cols; ++x) {
      const bool ok = src[x][0] != 0;
      flow[x] = ok ? decode(src[x]) : cv::Vec2f(0.f, 0.f);
      valid[x] = ok ? kValid : kInvalid;
    }
  }
  return out;
}

// The PNG of a flow field as a 16-bit BGR image, pixel = encode(flow, valid)
// (valid: the field's mask, all valid without one); the encoders of
// FlaggedFlowFromImage's formats.
template <typename Encode>
Bytes EncodeFlowImagePng(const FlowField& flow, Encode encode) {
  cv::Mat image(flow.flow.rows, flow.flow.cols, CV_16UC3);
  for (int y = 0; y < image.rows; ++y) {
    const cv::Vec2f* src = flow.flow.ptr<cv::Vec2f>(y);
    const uint8_t* valid =
        flow.valid.empty() ? nullptr : flow.valid.ptr<uint8_t>(y);
    cv::Vec3w* dst = image.ptr<cv::Vec3w>(y);
    for (int x = 0; x < image.cols; ++x) {
      dst[x] = encode(src[x], valid == nullptr || valid[x] != 0);
    }
  }
  return EncodePng(image);
}

}  // namespace

cv::Mat DecodePng16(ByteSpan bytes,
                    const fs::path& name,
                    int channels,
                    const std::string& what) {
  const ImageHeader header = CheckImage(bytes, name);
  if (header.codec != ImageCodec::kPng) {
    throw FileError(name,
                    what + " must be a PNG, file is " +
                        std::string(ImageCodecName(header.codec)));
  }
  if (header.bit_depth != 16 || header.channels != channels) {
    throw FileError(name,
                    what + " must be a 16-bit " + std::to_string(channels) +
                        "-channel PNG, file is " +
                        std::to_string(header.bit_depth) + "-bit with " +
                        std::to_string(header.channels) + " channel(s)");
  }
  cv::Mat image = DecodeImage(bytes, name, -1);
  if (image.depth() != CV_16U || image.channels() != channels) {
    throw FileError(name, what + ": decoder returned an unexpected type");
  }
  return image;
}

FlowField ReadKittiFlowPng(ByteSpan bytes, const fs::path& name) {
  const cv::Mat image = DecodePng16(bytes, name, 3, "KITTI flow PNG");
  return FlaggedFlowFromImage(image, [](const cv::Vec3w& bgr) {
    // BGR: [2] = R = u, [1] = G = v.
    return cv::Vec2f((bgr[2] - 32768.0f) / 64.0f, (bgr[1] - 32768.0f) / 64.0f);
  });
}

FlowField ReadKittiFlowPng(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  return ReadKittiFlowPng(bytes, path);
}

Bytes EncodeKittiFlowPng(const FlowField& flow) {
  CheckFlowField(flow);
  return EncodeFlowImagePng(flow, [](const cv::Vec2f& f, bool valid) {
    const float u = f[0];
    const float v = f[1];
    const bool ok = valid && std::fabs(u) <= 511.0f && std::fabs(v) <= 511.0f;
    // Invalid pixels as KITTI's own files store them: (32768, 32768, 0).
    return ok ? cv::Vec3w(
                    1, ToRaw(64.0 * v + 32768.0), ToRaw(64.0 * u + 32768.0))
              : cv::Vec3w(0, 32768, 32768);
  });
}

void WriteKittiFlowPng(const fs::path& path, const FlowField& flow) {
  WriteFileBytes(path, EncodeKittiFlowPng(flow));
}

ScalarField ReadScaledPng(ByteSpan bytes,
                          const fs::path& name,
                          const Uint16Encoding& encoding) {
  const cv::Mat image = DecodePng16(bytes, name, 1, "scaled uint16 PNG");
  ScalarField out;
  out.values.create(image.rows, image.cols, CV_32FC1);
  out.valid.create(image.rows, image.cols, CV_8UC1);
  const std::vector<uint16_t>& invalid = encoding.invalid_raw;
  // Every encoding in use has one invalid code (or none): two constant
  // compares instead of a search per pixel, so that the loop vectorises
  // (5 % of a CREStereo conversion's CPU before). A missing code is a
  // repeat, or a value no raw pixel can hold (-1).
  const bool two_codes = invalid.size() <= 2;
  const int code0 = invalid.empty() ? -1 : invalid[0];
  const int code1 = invalid.size() < 2 ? code0 : invalid[1];
  for (int y = 0; y < image.rows; ++y) {
    const uint16_t* src = image.ptr<uint16_t>(y);
    float* values = out.values.ptr<float>(y);
    uint8_t* valid = out.valid.ptr<uint8_t>(y);
    if (two_codes) {
      ScaleRawRow(
          src,
          values,
          valid,
          image.cols,
          encoding.scale,
          [code0, code1](int raw) { return (raw != code0) & (raw != code1); });
    } else {
      ScaleRawRow(
          src, values, valid, image.cols, encoding.scale, [&invalid](int raw) {
            return std::find(invalid.begin(), invalid.end(), raw) ==
                   invalid.end();
          });
    }
  }
  return out;
}

ScalarField ReadScaledPng(const fs::path& path,
                          const Uint16Encoding& encoding) {
  const Bytes bytes = ReadFileBytes(path);
  return ReadScaledPng(bytes, path, encoding);
}

Bytes EncodeScaledPng(const ScalarField& field,
                      const Uint16Encoding& encoding) {
  if (field.values.empty() || field.values.type() != CV_32FC1 ||
      (!field.valid.empty() && (field.valid.type() != CV_8UC1 ||
                                field.valid.size() != field.values.size()))) {
    throw std::invalid_argument(
        "EncodeScaledPng needs CV_32FC1 values and a CV_8UC1 mask");
  }
  const uint16_t invalid_code =
      encoding.invalid_raw.empty() ? 0 : encoding.invalid_raw.front();
  cv::Mat image(field.values.rows, field.values.cols, CV_16UC1);
  for (int y = 0; y < image.rows; ++y) {
    const float* src = field.values.ptr<float>(y);
    const uint8_t* valid =
        field.valid.empty() ? nullptr : field.valid.ptr<uint8_t>(y);
    uint16_t* dst = image.ptr<uint16_t>(y);
    for (int x = 0; x < image.cols; ++x) {
      if (valid != nullptr && valid[x] == 0) {
        dst[x] = invalid_code;
        continue;
      }
      const double raw = std::round(src[x] / encoding.scale);
      if (!(raw >= 0.0 && raw <= 65535.0)) {
        throw std::invalid_argument("EncodeScaledPng: value " +
                                    std::to_string(src[x]) +
                                    " is outside the encodable range");
      }
      dst[x] = static_cast<uint16_t>(raw);
      if (std::find(encoding.invalid_raw.begin(),
                    encoding.invalid_raw.end(),
                    dst[x]) != encoding.invalid_raw.end()) {
        throw std::invalid_argument("EncodeScaledPng: valid value " +
                                    std::to_string(src[x]) +
                                    " quantizes to an invalid code");
      }
    }
  }
  return EncodePng(image);
}

FlowField ReadVkitti2FlowPng(ByteSpan bytes, const fs::path& name) {
  const cv::Mat image = DecodePng16(bytes, name, 3, "Virtual KITTI 2 flow PNG");
  const double sx = image.cols - 1.0;
  const double sy = image.rows - 1.0;
  return FlaggedFlowFromImage(image, [sx, sy](const cv::Vec3w& bgr) {
    return cv::Vec2f(static_cast<float>((2.0 / 65535.0 * bgr[2] - 1.0) * sx),
                     static_cast<float>((2.0 / 65535.0 * bgr[1] - 1.0) * sy));
  });
}

FlowField ReadVkitti2FlowPng(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  return ReadVkitti2FlowPng(bytes, path);
}

Bytes EncodeVkitti2FlowPng(const FlowField& flow) {
  CheckFlowField(flow);
  const double sx = flow.flow.cols - 1.0;
  const double sy = flow.flow.rows - 1.0;
  if (sx <= 0 || sy <= 0) {
    throw std::invalid_argument(
        "EncodeVkitti2FlowPng needs at least 2x2 pixels");
  }
  return EncodeFlowImagePng(flow, [sx, sy](const cv::Vec2f& f, bool valid) {
    return valid ? cv::Vec3w(65535,
                             ToRaw((f[1] / sy + 1.0) * 65535.0 / 2.0),
                             ToRaw((f[0] / sx + 1.0) * 65535.0 / 2.0))
                 : cv::Vec3w(0, 0, 0);
  });
}

cv::Mat ReadDynamicReplicaDepthPng(ByteSpan bytes, const fs::path& name) {
  const cv::Mat image =
      DecodePng16(bytes, name, 1, "Dynamic Replica depth PNG");
  cv::Mat out(image.rows, image.cols, CV_32FC1);
  for (int y = 0; y < image.rows; ++y) {
    const uint16_t* src = image.ptr<uint16_t>(y);
    float* dst = out.ptr<float>(y);
    for (int x = 0; x < image.cols; ++x) dst[x] = HalfToFloat(src[x]);
  }
  return out;
}

cv::Mat ReadDynamicReplicaDepthPng(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  return ReadDynamicReplicaDepthPng(bytes, path);
}

FlowField ReadDynamicReplicaFlowPng(ByteSpan bytes, const fs::path& name) {
  const cv::Mat image = DecodePng16(bytes, name, 1, "Dynamic Replica flow PNG");
  if (image.cols % 2 != 0) {
    throw FileError(name,
                    "Dynamic Replica flow PNG width " +
                        std::to_string(image.cols) +
                        " is odd; expected 2W (u | v)");
  }
  const int w = image.cols / 2;
  FlowField out;
  out.flow.create(image.rows, w, CV_32FC2);
  out.valid.create(image.rows, w, CV_8UC1);
  for (int y = 0; y < image.rows; ++y) {
    const uint16_t* src = image.ptr<uint16_t>(y);
    cv::Vec2f* flow = out.flow.ptr<cv::Vec2f>(y);
    uint8_t* valid = out.valid.ptr<uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      const float u = HalfToFloat(src[x]);
      const float v = HalfToFloat(src[x + w]);
      const bool ok = std::isfinite(u) && std::isfinite(v);
      flow[x] = ok ? cv::Vec2f(u, v) : cv::Vec2f(0.f, 0.f);
      valid[x] = ok ? kValid : kInvalid;
    }
  }
  return out;
}

FlowField ReadDynamicReplicaFlowPng(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  return ReadDynamicReplicaFlowPng(bytes, path);
}

Bytes EncodeDynamicReplicaDepthPng(const cv::Mat& depth) {
  return EncodeFloatMapPng<uint16_t>(
      depth, "EncodeDynamicReplicaDepthPng", CV_16UC1, [](float value) {
        return FloatToHalf(value);
      });
}

Bytes EncodeDynamicReplicaFlowPng(const cv::Mat& flow) {
  if (flow.empty() || flow.type() != CV_32FC2) {
    throw std::invalid_argument("EncodeDynamicReplicaFlowPng needs CV_32FC2");
  }
  cv::Mat image(flow.rows, 2 * flow.cols, CV_16UC1);
  for (int y = 0; y < flow.rows; ++y) {
    for (int x = 0; x < flow.cols; ++x) {
      const cv::Vec2f f = flow.at<cv::Vec2f>(y, x);
      image.at<uint16_t>(y, x) = FloatToHalf(f[0]);
      image.at<uint16_t>(y, x + flow.cols) = FloatToHalf(f[1]);
    }
  }
  return EncodePng(image);
}

ScalarField ReadSintelDisparityPng(ByteSpan bytes, const fs::path& name) {
  const ImageHeader header = CheckImage(bytes, name);
  if (header.codec != ImageCodec::kPng || header.bit_depth != 8 ||
      header.channels != 3) {
    throw FileError(name,
                    "Sintel disparity must be an 8-bit RGB PNG, file is " +
                        std::string(ImageCodecName(header.codec)) + " with " +
                        std::to_string(header.bit_depth) + "-bit samples and " +
                        std::to_string(header.channels) + " channel(s)");
  }
  const cv::Mat image = DecodeImage(bytes, name, -1);
  if (image.type() != CV_8UC3) {
    throw FileError(name,
                    "Sintel disparity: decoder returned an unexpected type");
  }
  ScalarField out;
  out.values.create(image.rows, image.cols, CV_32FC1);
  out.valid = cv::Mat(image.rows, image.cols, CV_8UC1, cv::Scalar(kValid));
  for (int y = 0; y < image.rows; ++y) {
    const cv::Vec3b* src = image.ptr<cv::Vec3b>(y);
    float* dst = out.values.ptr<float>(y);
    for (int x = 0; x < image.cols; ++x) {
      // BGR: [2] = R, [1] = G, [0] = B. Exact in float (<= 24 significant
      // bits).
      dst[x] = 4.0f * src[x][2] + src[x][1] / 64.0f + src[x][0] / 16384.0f;
    }
  }
  return out;
}

ScalarField ReadSintelDisparityPng(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  return ReadSintelDisparityPng(bytes, path);
}

Bytes EncodeSintelDisparityPng(const cv::Mat& disparity) {
  return EncodeFloatMapPng<cv::Vec3b>(
      disparity, "EncodeSintelDisparityPng", CV_8UC3, [](float value) {
        const double d = value;
        if (!(d >= 0.0 && d < 1024.0)) {
          throw std::invalid_argument(
              "EncodeSintelDisparityPng: value outside [0, 1024)");
        }
        // 18-bit fixed point with 14 fractional bits: R holds bits 16..23 of
        // d * 2^14 / 4, i.e. code = round(d * 2^14), R = code >> 16, ...
        const long code = std::min(std::lround(d * 16384.0), (1l << 24) - 1);
        return cv::Vec3b(static_cast<uint8_t>(code & 0xff),
                         static_cast<uint8_t>((code >> 8) & 0xff),
                         static_cast<uint8_t>(code >> 16));
      });
}

FlowField ReadKubricFlowPng(ByteSpan bytes,
                            const fs::path& name,
                            const KubricRange& range) {
  if (!std::isfinite(range.min) || !std::isfinite(range.max) ||
      !(range.max >= range.min)) {
    throw FileError(name,
                    "Kubric flow range [" + std::to_string(range.min) + ", " +
                        std::to_string(range.max) + "] is invalid");
  }
  const cv::Mat image = DecodePng16(bytes, name, 3, "Kubric flow PNG");
  const double step = (range.max - range.min) / 65535.0;
  FlowField out;
  out.flow.create(image.rows, image.cols, CV_32FC2);
  out.valid = cv::Mat(image.rows, image.cols, CV_8UC1, cv::Scalar(kValid));
  for (int y = 0; y < image.rows; ++y) {
    const cv::Vec3w* src = image.ptr<cv::Vec3w>(y);
    cv::Vec2f* flow = out.flow.ptr<cv::Vec2f>(y);
    for (int x = 0; x < image.cols; ++x) {
      // BGR: [2] = R = delta row (v), [1] = G = delta column (u).
      flow[x] = cv::Vec2f(static_cast<float>(src[x][1] * step + range.min),
                          static_cast<float>(src[x][2] * step + range.min));
    }
  }
  return out;
}

FlowField ReadKubricFlowPng(const fs::path& path, const KubricRange& range) {
  const Bytes bytes = ReadFileBytes(path);
  return ReadKubricFlowPng(bytes, path, range);
}

Bytes EncodeKubricFlowPng(const cv::Mat& flow, const KubricRange& range) {
  if (flow.empty() || flow.type() != CV_32FC2 || !(range.max > range.min)) {
    throw std::invalid_argument(
        "EncodeKubricFlowPng needs CV_32FC2 and max > min");
  }
  const double inv = 65535.0 / (range.max - range.min);
  cv::Mat image(flow.rows, flow.cols, CV_16UC3);
  for (int y = 0; y < flow.rows; ++y) {
    for (int x = 0; x < flow.cols; ++x) {
      const cv::Vec2f f = flow.at<cv::Vec2f>(y, x);
      image.at<cv::Vec3w>(y, x) = cv::Vec3w(
          0, ToRaw((f[0] - range.min) * inv), ToRaw((f[1] - range.min) * inv));
    }
  }
  return EncodePng(image);
}

}  // namespace panconvert
