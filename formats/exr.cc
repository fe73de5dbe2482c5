#include "formats/exr.h"

#include "formats/half.h"

#include <OpenEXR/IexBaseExc.h>
#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfIO.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfOutputFile.h>

#include <cstring>
#include <mutex>
#include <stdexcept>

namespace panconvert {

namespace fs = std::filesystem;

namespace {

constexpr uint64_t kMaxExpansion = 1100;
constexpr uint64_t kExpansionAllowance = uint64_t{1} << 22;

// Read-only in-memory stream; running past the end throws (as OpenEXR's
// file streams do), which InputFile turns into an exception.
class MemoryIStream : public Imf::IStream {
 public:
  MemoryIStream(ByteSpan bytes, const std::string& name)
      : Imf::IStream(name.c_str()), bytes_(bytes) {}

  bool read(char c[], int n) override {
    if (n < 0 || static_cast<uint64_t>(n) > bytes_.size() - pos_) {
      throw Iex::InputExc("unexpected end of file");
    }
    std::memcpy(c, bytes_.data() + pos_, static_cast<size_t>(n));
    pos_ += static_cast<uint64_t>(n);
    return pos_ < bytes_.size();
  }
  uint64_t tellg() override { return pos_; }
  void seekg(uint64_t pos) override {
    if (pos > bytes_.size()) throw Iex::InputExc("seek past end of file");
    pos_ = pos;
  }

 private:
  ByteSpan bytes_;
  uint64_t pos_ = 0;
};

class MemoryOStream : public Imf::OStream {
 public:
  MemoryOStream() : Imf::OStream("memory") {}
  void write(const char c[], int n) override {
    if (pos_ + static_cast<uint64_t>(n) > bytes_.size())
      bytes_.resize(pos_ + n);
    std::memcpy(bytes_.data() + pos_, c, static_cast<size_t>(n));
    pos_ += static_cast<uint64_t>(n);
  }
  uint64_t tellp() override { return pos_; }
  void seekp(uint64_t pos) override { pos_ = pos; }
  Bytes Take() { return std::move(bytes_); }

 private:
  Bytes bytes_;
  uint64_t pos_ = 0;
};

void LimitLibrarySizes() {
  static std::once_flag once;
  std::call_once(once, [] {
    Imf::Header::setMaxImageSize(static_cast<int>(kMaxImageSide),
                                 static_cast<int>(kMaxImageSide));
    Imf::Header::setMaxTileSize(static_cast<int>(kMaxImageSide),
                                static_cast<int>(kMaxImageSide));
  });
}

// OpenEXR parses some attribute types by their content rather than their
// declared size (chlist reads until its terminator, preview allocates
// width*height*4, fixed-size types read sizeof(T)); a mismatch would let the
// library run on into following bytes. Check each against its declared size.
void CheckAttributeValue(const std::string& attribute,
                         const std::string& type,
                         ByteSpan value,
                         const ByteReader& in) {
  static const std::pair<const char*, size_t> kFixed[] = {
      {"box2i", 16},      {"box2f", 16},   {"chromaticities", 32},
      {"compression", 1}, {"double", 8},   {"envmap", 1},
      {"float", 4},       {"int", 4},      {"keycode", 28},
      {"lineOrder", 1},   {"m33f", 36},    {"m33d", 72},
      {"m44f", 64},       {"m44d", 128},   {"rational", 8},
      {"tiledesc", 9},    {"timecode", 8}, {"v2i", 8},
      {"v2f", 8},         {"v2d", 16},     {"v3i", 12},
      {"v3f", 12},        {"v3d", 24},     {"deepImageState", 1}};
  const std::string where =
      "corrupt OpenEXR: attribute '" + attribute + "' of type '" + type + "'";
  for (const auto& [name, bytes] : kFixed) {
    if (type == name) {
      if (value.size() != bytes) {
        in.Fail(where + " has " + std::to_string(value.size()) +
                " bytes, expected " + std::to_string(bytes));
      }
      return;
    }
  }
  if (type == "chlist") {
    ByteReader c(value, in.name());
    while (true) {
      if (c.remaining() == 0) in.Fail(where + " is not terminated");
      if (c.Peek("chlist") == 0) {
        c.Skip(1, "chlist end");
        break;
      }
      size_t length = 0;
      while (c.U8("chlist channel name") != 0) {
        if (++length > 255) in.Fail(where + ": channel name too long");
      }
      c.Skip(
          16,
          "chlist channel");  // type, pLinear + reserved, xSampling, ySampling
    }
    if (c.remaining() != 0) in.Fail(where + " has trailing bytes");
  } else if (type == "preview") {
    ByteReader p(value, in.name());
    const uint64_t w = p.U32LE("preview width");
    const uint64_t h = p.U32LE("preview height");
    if (w * h * 4 != p.remaining())
      in.Fail(where + " size does not match its width x height");
  } else if (type == "idmanifest") {
    in.Fail(where + " is not supported");
  }
}

// Walks the attribute list(s) of the header and checks every declared
// attribute size against the bytes left, before OpenEXR (which allocates an
// attribute's declared size before reading it) sees the file.
void CheckHeaderSizes(ByteSpan bytes, const fs::path& name) {
  ByteReader in(bytes, name);
  in.Skip(4, "EXR magic");
  const uint32_t version = in.U32LE("EXR version");
  const bool multipart = (version & 0x1000u) != 0;
  auto read_string = [&](const char* what) {
    std::string s;
    while (true) {
      const uint8_t c = in.U8(std::string("EXR ") + what);
      if (c == 0) return s;
      s.push_back(static_cast<char>(c));
      if (s.size() > 255)
        in.Fail(std::string("corrupt OpenEXR: ") + what + " too long");
    }
  };
  for (int part = 0;; ++part) {
    if (part > 4096) in.Fail("corrupt OpenEXR: too many parts");
    for (int attribute = 0;; ++attribute) {
      if (attribute > 4096)
        in.Fail("corrupt OpenEXR: too many header attributes");
      if (in.Peek("EXR header") == 0) {
        in.Skip(1, "EXR header end");
        break;
      }
      const std::string attribute_name = read_string("attribute name");
      const std::string type = read_string("attribute type");
      const int32_t size = in.I32LE("EXR attribute size");
      if (size < 0 || static_cast<uint64_t>(size) > in.remaining()) {
        in.Fail("truncated: EXR attribute '" + attribute_name + "' declares " +
                std::to_string(size) + " bytes, " +
                std::to_string(in.remaining()) + " bytes left");
      }
      const ByteSpan value =
          in.Take(static_cast<uint64_t>(size), "EXR attribute");
      CheckAttributeValue(attribute_name, type, value, in);
    }
    if (!multipart || in.Peek("EXR part list") == 0) break;
  }
}

ExrImage Decode(ByteSpan bytes, const fs::path& name) {
  CheckHeaderSizes(bytes, name);
  MemoryIStream stream(bytes, name.string());
  Imf::InputFile file(stream);
  const Imath::Box2i dw = file.header().dataWindow();
  const int64_t width = int64_t{dw.max.x} - dw.min.x + 1;
  const int64_t height = int64_t{dw.max.y} - dw.min.y + 1;
  CheckImageSize(name, width, height, "EXR data window");
  ExrImage image;
  image.width = static_cast<int>(width);
  image.height = static_cast<int>(height);
  const Imf::ChannelList& channels = file.header().channels();
  uint64_t decoded = 0;
  for (auto it = channels.begin(); it != channels.end(); ++it) {
    if (it.channel().xSampling != 1 || it.channel().ySampling != 1) {
      throw FileError(name,
                      std::string("EXR channel '") + it.name() +
                          "' is subsampled; not supported");
    }
    decoded += static_cast<uint64_t>(width) * height * 4;
  }
  if (decoded > kMaxExpansion * bytes.size() + kExpansionAllowance) {
    throw FileError(name,
                    "EXR header declares " + std::to_string(width) + "x" +
                        std::to_string(height) + " with " +
                        std::to_string(decoded / (width * height * 4)) +
                        " channels, more than a file of " +
                        std::to_string(bytes.size()) + " bytes can hold");
  }
  // Buffers in the stored type; base pointers are offset by the data window
  // origin as OpenEXR expects (computed in integers, no out-of-range pointer
  // arithmetic).
  std::vector<std::vector<uint32_t>> buffers;
  std::vector<Imf::PixelType> types;
  Imf::FrameBuffer frame;
  for (auto it = channels.begin(); it != channels.end(); ++it) {
    const Imf::PixelType type = it.channel().type;
    const size_t elem = type == Imf::HALF ? 2 : 4;
    buffers.emplace_back(static_cast<size_t>(width * height));
    types.push_back(type);
    const intptr_t base = reinterpret_cast<intptr_t>(buffers.back().data()) -
                          (static_cast<intptr_t>(dw.min.x) +
                           static_cast<intptr_t>(dw.min.y) * width) *
                              static_cast<intptr_t>(elem);
    frame.insert(it.name(),
                 Imf::Slice(type,
                            reinterpret_cast<char*>(base),
                            elem,
                            elem * static_cast<size_t>(width)));
    image.channels.push_back({it.name(),
                              type == Imf::HALF    ? ExrPixelType::kHalf
                              : type == Imf::FLOAT ? ExrPixelType::kFloat
                                                   : ExrPixelType::kUInt,
                              cv::Mat()});
  }
  file.setFrameBuffer(frame);
  file.readPixels(dw.min.y, dw.max.y);
  for (size_t c = 0; c < image.channels.size(); ++c) {
    ExrChannel& ch = image.channels[c];
    if (types[c] == Imf::UINT) {
      ch.values.create(image.height, image.width, CV_32SC1);
      std::memcpy(ch.values.data, buffers[c].data(), buffers[c].size() * 4);
    } else if (types[c] == Imf::FLOAT) {
      ch.values.create(image.height, image.width, CV_32FC1);
      std::memcpy(ch.values.data, buffers[c].data(), buffers[c].size() * 4);
    } else {
      ch.values.create(image.height, image.width, CV_32FC1);
      const uint16_t* half =
          reinterpret_cast<const uint16_t*>(buffers[c].data());
      float* dst = ch.values.ptr<float>();
      for (size_t i = 0; i < static_cast<size_t>(width * height); ++i) {
        dst[i] = HalfToFloat(half[i]);
      }
    }
  }
  return image;
}

}  // namespace

const ExrChannel* ExrImage::Find(const std::string& channel) const {
  for (const ExrChannel& c : channels) {
    if (c.name == channel) return &c;
  }
  return nullptr;
}

ExrImage ReadExr(ByteSpan bytes, const fs::path& name) {
  if (bytes.empty()) throw FileError(name, "empty file, expected OpenEXR");
  static constexpr uint8_t kMagic[4] = {0x76, 0x2f, 0x31, 0x01};
  if (bytes.size() < 4 || !std::equal(kMagic, kMagic + 4, bytes.begin())) {
    throw FileError(name, "bad magic: not an OpenEXR file");
  }
  LimitLibrarySizes();
  try {
    return Decode(bytes, name);
  } catch (const FileError&) {
    throw;
  } catch (const std::exception& e) {
    throw FileError(name,
                    std::string("corrupt or truncated OpenEXR: ") + e.what());
  }
}

ExrImage ReadExr(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  return ReadExr(bytes, path);
}

Bytes EncodeExr(const ExrImage& image) {
  if (image.channels.empty())
    throw std::invalid_argument("EncodeExr: no channels");
  Imf::Header header(image.width, image.height);
  header.compression() = Imf::ZIP_COMPRESSION;
  std::vector<std::vector<uint32_t>> buffers;
  Imf::FrameBuffer frame;
  for (const ExrChannel& c : image.channels) {
    const bool is_uint = c.type == ExrPixelType::kUInt;
    if (c.values.rows != image.height || c.values.cols != image.width ||
        c.values.type() != (is_uint ? CV_32SC1 : CV_32FC1)) {
      throw std::invalid_argument("EncodeExr: channel '" + c.name +
                                  "' has a bad size/type");
    }
    const Imf::PixelType type = c.type == ExrPixelType::kHalf    ? Imf::HALF
                                : c.type == ExrPixelType::kFloat ? Imf::FLOAT
                                                                 : Imf::UINT;
    header.channels().insert(c.name, Imf::Channel(type));
    const size_t n = static_cast<size_t>(image.width) * image.height;
    buffers.emplace_back(n);
    const cv::Mat values =
        c.values.isContinuous() ? c.values : c.values.clone();
    if (type == Imf::HALF) {
      uint16_t* half = reinterpret_cast<uint16_t*>(buffers.back().data());
      for (size_t i = 0; i < n; ++i)
        half[i] = FloatToHalf(values.ptr<float>()[i]);
    } else {
      std::memcpy(buffers.back().data(), values.data, n * 4);
    }
    const size_t elem = type == Imf::HALF ? 2 : 4;
    frame.insert(c.name,
                 Imf::Slice(type,
                            reinterpret_cast<char*>(buffers.back().data()),
                            elem,
                            elem * static_cast<size_t>(image.width)));
  }
  MemoryOStream stream;
  {
    Imf::OutputFile file(stream, header);
    file.setFrameBuffer(frame);
    file.writePixels(image.height);
  }
  return stream.Take();
}

}  // namespace panconvert
