#include "formats/pfm.h"

#include <charconv>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>

namespace panconvert {

namespace fs = std::filesystem;

namespace {

bool IsSpace(uint8_t c) {
  return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' ||
         c == '\f';
}

// Reads one whitespace-delimited token (skipping leading whitespace); at most
// 64 characters, so a binary file cannot make the header scan expensive.
std::string Token(ByteReader& in, const std::string& what) {
  while (in.remaining() > 0 && IsSpace(in.Peek(what))) in.Skip(1, what);
  std::string token;
  while (in.remaining() > 0 && !IsSpace(in.Peek(what))) {
    token.push_back(static_cast<char>(in.U8(what)));
    if (token.size() > 64) in.Fail("bad PFM header: " + what + " is too long");
  }
  if (token.empty()) in.Fail("truncated: PFM header ends before " + what);
  return token;
}

int64_t ParseInt(ByteReader& in,
                 const std::string& token,
                 const std::string& what) {
  int64_t value = 0;
  const auto [ptr, ec] =
      std::from_chars(token.data(), token.data() + token.size(), value);
  if (ec != std::errc() || ptr != token.data() + token.size()) {
    in.Fail("bad PFM header: " + what + " '" + token + "' is not an integer");
  }
  return value;
}

// The bytes of the PFM file being read, one buffer per thread reused for
// every file: the readers decode each file and drop its bytes, so a fresh
// zero-filled buffer per file (6.2 MB for a 960x540 flow) was only page
// faults and memset. The decoded images own their own memory.
Bytes& FileBytesScratch() {
  thread_local Bytes bytes;
  return bytes;
}

// One row of a 3-channel PFM (u, v, unused) as flow: (u, v) and valid where
// both are finite, (0, 0) and invalid elsewhere. `src` holds the row's
// 3 * width floats in the file's byte order (swap: a big-endian file on this
// little-endian host).
void FlowRowFromPfm(
    const uint8_t* src, int width, bool swap, float* dst, uint8_t* valid) {
  for (int x = 0; x < width; ++x) {
    uint32_t words[2];
    std::memcpy(words, src + 12 * static_cast<size_t>(x), 8);
    if (swap) {
      words[0] = __builtin_bswap32(words[0]);
      words[1] = __builtin_bswap32(words[1]);
    }
    float u, v;
    std::memcpy(&u, &words[0], 4);
    std::memcpy(&v, &words[1], 4);
    const bool ok = std::isfinite(u) && std::isfinite(v);
    dst[2 * x] = ok ? u : 0.0f;
    dst[2 * x + 1] = ok ? v : 0.0f;
    valid[x] = ok ? kValid : kInvalid;
  }
}

void CheckFlowChannels(int channels, const fs::path& name) {
  if (channels != 3) {
    throw FileError(name,
                    "PFM holds " + std::to_string(channels) +
                        " channel(s); flow needs a 3-channel 'PF' file");
  }
}

}  // namespace

PfmHeader ReadPfmHeader(ByteSpan bytes, const fs::path& name) {
  ByteReader in(bytes, name);
  if (bytes.empty()) in.Fail("empty file, expected a PFM header");
  PfmHeader header;
  ByteSpan magic = in.Take(2, "PFM magic");
  if (magic[0] != 'P' || (magic[1] != 'F' && magic[1] != 'f')) {
    in.Fail("bad magic: expected PFM 'PF' or 'Pf'");
  }
  header.channels = magic[1] == 'F' ? 3 : 1;
  in.Need(1, "PFM header");
  if (!IsSpace(bytes[2])) in.Fail("bad magic: expected PFM 'PF' or 'Pf'");
  const int64_t width = ParseInt(in, Token(in, "width"), "width");
  const int64_t height = ParseInt(in, Token(in, "height"), "height");
  CheckImageSize(name, width, height, "PFM header");
  const std::string scale_token = Token(in, "scale");
  double scale = 0.0;
  const auto [ptr, ec] = std::from_chars(
      scale_token.data(), scale_token.data() + scale_token.size(), scale);
  if (ec != std::errc() || ptr != scale_token.data() + scale_token.size() ||
      !std::isfinite(scale) || scale == 0.0) {
    in.Fail("bad PFM header: scale '" + scale_token +
            "' must be a non-zero finite number (its sign is the byte order)");
  }
  header.scale = scale;
  header.byte_order =
      scale < 0 ? PfmByteOrder::kLittleEndian : PfmByteOrder::kBigEndian;
  // Exactly one whitespace byte ends the header ("\r\n" tolerated).
  in.Skip(1, "PFM header end");
  const uint64_t payload =
      static_cast<uint64_t>(width) * height * header.channels * sizeof(float);
  if (in.remaining() == payload + 1 && bytes[in.offset() - 1] == '\r' &&
      bytes[in.offset()] == '\n') {
    in.Skip(1, "PFM header end");
  }
  if (in.remaining() != payload) {
    in.Fail(
        std::string(in.remaining() < payload ? "truncated" : "trailing data") +
        ": PFM header declares " + std::to_string(width) + "x" +
        std::to_string(height) + "x" + std::to_string(header.channels) +
        " float32 (" + std::to_string(payload) + " bytes of data), file has " +
        std::to_string(in.remaining()) + " bytes after the header");
  }
  header.width = static_cast<int>(width);
  header.height = static_cast<int>(height);
  header.data_offset = in.offset();
  return header;
}

PfmImage ReadPfm(ByteSpan bytes, const fs::path& name) {
  PfmImage image;
  image.header = ReadPfmHeader(bytes, name);
  const PfmHeader& h = image.header;
  image.data.create(h.height, h.width, CV_MAKETYPE(CV_32F, h.channels));
  const size_t row_bytes = static_cast<size_t>(h.width) * h.channels * 4;
  for (int y = 0; y < h.height; ++y) {
    // Stored row y is image row H-1-y.
    uint8_t* dst = image.data.ptr<uint8_t>(h.height - 1 - y);
    std::memcpy(dst, bytes.data() + h.data_offset + y * row_bytes, row_bytes);
    if (h.byte_order == PfmByteOrder::kBigEndian) {
      uint32_t* words = reinterpret_cast<uint32_t*>(dst);
      for (size_t i = 0; i < row_bytes / 4; ++i) {
        words[i] = __builtin_bswap32(words[i]);
      }
    }
  }
  return image;
}

PfmImage ReadPfm(const fs::path& path) {
  Bytes& bytes = FileBytesScratch();
  ReadFileBytesInto(path, &bytes);
  return ReadPfm(bytes, path);
}

FlowField PfmToFlow(const PfmImage& image, const fs::path& name) {
  CheckFlowChannels(image.data.channels(), name);
  FlowField out;
  out.flow.create(image.data.rows, image.data.cols, CV_32FC2);
  out.valid.create(image.data.rows, image.data.cols, CV_8UC1);
  for (int y = 0; y < image.data.rows; ++y) {
    // Decoded floats are in host order.
    FlowRowFromPfm(image.data.ptr<uint8_t>(y),
                   image.data.cols,
                   /*swap=*/false,
                   out.flow.ptr<float>(y),
                   out.valid.ptr<uint8_t>(y));
  }
  return out;
}

FlowField DecodePfmFlow(ByteSpan bytes, const fs::path& name) {
  const PfmHeader h = ReadPfmHeader(bytes, name);
  CheckFlowChannels(h.channels, name);
  FlowField out;
  out.flow.create(h.height, h.width, CV_32FC2);
  out.valid.create(h.height, h.width, CV_8UC1);
  const size_t row_bytes = static_cast<size_t>(h.width) * 3 * sizeof(float);
  const bool swap = h.byte_order == PfmByteOrder::kBigEndian;
  for (int y = 0; y < h.height; ++y) {
    // Stored row y is image row H-1-y.
    const uint8_t* src = bytes.data() + h.data_offset + y * row_bytes;
    const int row = h.height - 1 - y;
    FlowRowFromPfm(src,
                   h.width,
                   swap,
                   out.flow.ptr<float>(row),
                   out.valid.ptr<uint8_t>(row));
  }
  return out;
}

FlowField ReadPfmFlow(const fs::path& path) {
  Bytes& bytes = FileBytesScratch();
  ReadFileBytesInto(path, &bytes);
  return DecodePfmFlow(bytes, path);
}

Bytes EncodePfm(const cv::Mat& image, PfmByteOrder order) {
  if (image.empty() || image.depth() != CV_32F || image.channels() < 1 ||
      image.channels() > 3) {
    throw std::invalid_argument("EncodePfm needs a CV_32FC1/2/3 image");
  }
  const int in_channels = image.channels();
  const int channels = in_channels == 1 ? 1 : 3;
  const bool little = order == PfmByteOrder::kLittleEndian;
  const std::string header = std::string(channels == 3 ? "PF" : "Pf") + "\n" +
                             std::to_string(image.cols) + " " +
                             std::to_string(image.rows) + "\n" +
                             (little ? "-1" : "1") + "\n";
  Bytes out(header.begin(), header.end());
  out.reserve(header.size() +
              static_cast<size_t>(image.rows) * image.cols * channels * 4);
  for (int y = image.rows - 1; y >= 0; --y) {
    const float* row = image.ptr<float>(y);
    for (int x = 0; x < image.cols; ++x) {
      for (int c = 0; c < channels; ++c) {
        const float value = c < in_channels ? row[x * in_channels + c] : 0.f;
        uint32_t bits = std::bit_cast<uint32_t>(value);
        if (!little) bits = __builtin_bswap32(bits);
        AppendU32LE(out, bits);
      }
    }
  }
  return out;
}

void WritePfm(const fs::path& path, const cv::Mat& image, PfmByteOrder order) {
  WriteFileBytes(path, EncodePfm(image, order));
}

}  // namespace panconvert
