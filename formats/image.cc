#include "formats/image.h"

#include "core/types.h"
#include "formats/jpeg_decode.h"
#include "formats/png_decode.h"

#include <opencv2/imgcodecs.hpp>

#include <array>
#include <cstring>
#include <libdeflate.h>
#include <map>
#include <mutex>
#include <string>
#include <utility>
#include <zlib.h>

namespace panconvert {

namespace fs = std::filesystem;

namespace {

// Deflate and JPEG cannot expand data by more than about 1:1032; anything
// claiming a larger decoded size than this many bytes per file byte (plus a
// small allowance) is refused before decoding.
constexpr uint64_t kMaxExpansion = 1100;
constexpr uint64_t kExpansionAllowance = uint64_t{1} << 22;

const std::array<uint8_t, 8> kPngSignature = {
    0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};

// The PNG chunk CRC is the CRC-32 of ISO 3309 (as the PNG specification
// says), zlib's and libdeflate's. Every passed-through PNG is checked, and
// libdeflate's carry-less multiply code runs at ~14 GB/s here against ~6 GB/s
// for zlib 1.2.13's word-at-a-time one (0.4 GB/s for a byte table).
uint32_t Crc32(ByteSpan data) {
  return libdeflate_crc32(0, data.data(), data.size());
}

void CheckDecodedSize(const fs::path& name,
                      const ImageHeader& h,
                      size_t file_size) {
  CheckImageSize(name,
                 h.width,
                 h.height,
                 std::string(ImageCodecName(h.codec)) + " header");
  const uint64_t decoded = static_cast<uint64_t>(h.width) * h.height *
                           std::max(h.channels, 1) * (h.bit_depth > 8 ? 2 : 1);
  if (decoded > kMaxExpansion * file_size + kExpansionAllowance) {
    throw FileError(name,
                    std::string(ImageCodecName(h.codec)) + " header declares " +
                        std::to_string(h.width) + "x" +
                        std::to_string(h.height) + ", more than a file of " +
                        std::to_string(file_size) + " bytes can hold");
  }
}

// The 13 bytes of a PNG IHDR chunk: size, bit depth and colour type checked.
ImageHeader ParsePngIhdr(ByteSpan ihdr_data, const fs::path& name) {
  ByteReader ihdr(ihdr_data, name);
  ImageHeader h;
  h.codec = ImageCodec::kPng;
  h.width = static_cast<int>(std::min<uint32_t>(ihdr.U32BE("width"), 1u << 30));
  h.height =
      static_cast<int>(std::min<uint32_t>(ihdr.U32BE("height"), 1u << 30));
  h.bit_depth = ihdr.U8("bit depth");
  const uint8_t colour_type = ihdr.U8("colour type");
  switch (colour_type) {
    case 0:
      h.channels = 1;
      break;
    case 2:
      h.channels = 3;
      break;
    case 3:
      h.channels = 3;
      break;  // palette, decoded to colour
    case 4:
      h.channels = 2;
      break;
    case 6:
      h.channels = 4;
      break;
    default:
      ihdr.Fail("corrupt PNG: colour type " + std::to_string(colour_type));
  }
  if (h.bit_depth != 1 && h.bit_depth != 2 && h.bit_depth != 4 &&
      h.bit_depth != 8 && h.bit_depth != 16) {
    ihdr.Fail("corrupt PNG: bit depth " + std::to_string(h.bit_depth));
  }
  return h;
}

ImageHeader CheckPng(ByteSpan bytes, const fs::path& name) {
  ByteReader in(bytes, name);
  in.Skip(8, "PNG signature");
  ImageHeader h;
  h.codec = ImageCodec::kPng;
  bool seen_ihdr = false;
  bool seen_idat = false;
  while (true) {
    const uint32_t length = in.U32BE("PNG chunk length");
    if (length > 0x7fffffffu)
      in.Fail("bad PNG chunk length " + std::to_string(length));
    const size_t type_offset = in.offset();
    ByteSpan type = in.Take(4, "PNG chunk type");
    const std::string type_name(type.begin(), type.end());
    ByteSpan data = in.Take(length, "PNG chunk '" + type_name + "'");
    const uint32_t stored_crc = in.U32BE("PNG chunk '" + type_name + "' CRC");
    if (Crc32(bytes.subspan(type_offset, 4 + length)) != stored_crc) {
      in.Fail("corrupt PNG: CRC mismatch in chunk '" + type_name +
              "' at offset " + std::to_string(type_offset - 4));
    }
    if (!seen_ihdr) {
      if (type_name != "IHDR" || length != 13) {
        in.Fail("corrupt PNG: first chunk must be a 13-byte IHDR");
      }
      h = ParsePngIhdr(data, name);
      CheckDecodedSize(name, h, bytes.size());
      seen_ihdr = true;
      continue;
    }
    if (type_name == "IDAT") seen_idat = true;
    if (type_name == "IEND") break;
  }
  if (!seen_idat) in.Fail("corrupt PNG: no IDAT chunk");
  return h;
}

bool IsSof(uint8_t marker) {
  return marker >= 0xc0 && marker <= 0xcf && marker != 0xc4 && marker != 0xc8 &&
         marker != 0xcc;
}

ImageHeader CheckJpeg(ByteSpan bytes, const fs::path& name) {
  ByteReader in(bytes, name);
  in.Skip(2, "JPEG SOI");
  ImageHeader h;
  h.codec = ImageCodec::kJpeg;
  bool seen_sof = false;
  bool seen_sos = false;
  while (true) {
    // Next marker: 0xFF (fill bytes allowed) then a code.
    if (in.U8("JPEG marker") != 0xff) {
      in.Fail("corrupt JPEG: expected a marker at offset " +
              std::to_string(in.offset() - 1));
    }
    uint8_t code = in.U8("JPEG marker");
    while (code == 0xff) code = in.U8("JPEG marker");
    if (code == 0xd9) break;                                       // EOI
    if (code == 0x01 || (code >= 0xd0 && code <= 0xd7)) continue;  // no length
    const uint16_t length = in.U16BE("JPEG segment length");
    if (length < 2) in.Fail("corrupt JPEG: segment length < 2");
    ByteSpan segment = in.Take(length - 2u, "JPEG segment");
    if (IsSof(code)) {
      ByteReader sof(segment, name);
      h.bit_depth = sof.U8("JPEG precision");
      h.height = sof.U16BE("JPEG height");
      h.width = sof.U16BE("JPEG width");
      h.channels = sof.U8("JPEG components");
      if (h.height == 0) in.Fail("unsupported JPEG: height 0 (DNL marker)");
      CheckDecodedSize(name, h, bytes.size());
      seen_sof = true;
    }
    if (code == 0xda) {  // SOS: entropy-coded data follows until a marker.
      if (!seen_sof) in.Fail("corrupt JPEG: scan before frame header");
      seen_sos = true;
      // Scan the entropy-coded data directly (this loop sees every byte).
      size_t pos = in.offset();
      const size_t end = bytes.size();
      while (true) {
        if (pos + 1 >= end) {
          in.Fail(
              "truncated: JPEG scan data ends without an EOI marker (file "
              "has " +
              std::to_string(end) + " bytes)");
        }
        if (bytes[pos] != 0xff) {
          // Entropy-coded bytes are 0xFF about once in 256: memchr's vector
          // search skips to the next one (the byte loop was 1.6 % of a
          // CREStereo conversion's CPU).
          const void* ff = std::memchr(&bytes[pos], 0xff, end - pos);
          pos = ff == nullptr
                    ? end - 1
                    : static_cast<size_t>(static_cast<const uint8_t*>(ff) -
                                          bytes.data());
          continue;
        }
        const uint8_t next = bytes[pos + 1];
        if (next == 0x00 || (next >= 0xd0 && next <= 0xd7)) {
          pos += 2;  // stuffed byte or restart marker
        } else if (next == 0xff) {
          ++pos;  // fill byte
        } else {
          break;  // a marker: the outer loop reads it
        }
      }
      in.Seek(pos, "JPEG marker");
    }
  }
  if (!seen_sof || !seen_sos)
    in.Fail("corrupt JPEG: no frame or scan before EOI");
  return h;
}

bool IsSpace(uint8_t c) {
  return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' ||
         c == '\f';
}

int64_t PnmNumber(ByteReader& in, const std::string& what) {
  while (true) {
    const uint8_t c = in.Peek("PNM " + what);
    if (IsSpace(c)) {
      in.Skip(1, what);
    } else if (c == '#') {
      while (in.U8("PNM comment") != '\n') {
      }
    } else {
      break;
    }
  }
  int64_t value = 0;
  int digits = 0;
  while (in.remaining() > 0 && in.Peek(what) >= '0' && in.Peek(what) <= '9') {
    value = value * 10 + (in.U8(what) - '0');
    if (++digits > 9) in.Fail("bad PNM header: " + what + " is too large");
  }
  if (digits == 0) in.Fail("bad PNM header: " + what + " is not a number");
  return value;
}

// A PNM header, what it declares and what the file holds after it.
struct PnmLayout {
  ImageHeader header;
  int64_t maxval = 0;
  uint64_t payload = 0;       // bytes the header declares
  uint64_t after_header = 0;  // bytes the file holds after the header
};

// Throws FileError on a malformed header or a payload shorter than declared.
PnmLayout ParsePnm(ByteSpan bytes, const fs::path& name) {
  ByteReader in(bytes, name);
  in.Skip(1, "PNM magic");
  const uint8_t kind = in.U8("PNM magic");
  PnmLayout pnm;
  ImageHeader& h = pnm.header;
  h.codec = ImageCodec::kPnm;
  h.channels = kind == '6' ? 3 : 1;
  const int64_t width = PnmNumber(in, "width");
  const int64_t height = PnmNumber(in, "height");
  CheckImageSize(name, width, height, "PNM header");
  pnm.maxval = PnmNumber(in, "maxval");
  if (pnm.maxval < 1 || pnm.maxval > 65535) {
    in.Fail("bad PNM header: maxval " + std::to_string(pnm.maxval));
  }
  if (!IsSpace(in.U8("PNM header end"))) in.Fail("bad PNM header end");
  h.width = static_cast<int>(width);
  h.height = static_cast<int>(height);
  h.bit_depth = pnm.maxval < 256 ? 8 : 16;
  pnm.payload =
      static_cast<uint64_t>(width) * height * h.channels * (h.bit_depth / 8);
  pnm.after_header = in.remaining();
  if (pnm.after_header < pnm.payload) {
    in.Fail("truncated: PNM header declares " + std::to_string(width) + "x" +
            std::to_string(height) + "x" + std::to_string(h.channels) + " (" +
            std::to_string(pnm.payload) + " bytes), file has " +
            std::to_string(pnm.after_header) + " bytes after the header");
  }
  return pnm;
}

ImageHeader CheckPnm(ByteSpan bytes, const fs::path& name) {
  return ParsePnm(bytes, name).header;
}

ImageHeader CheckWebp(ByteSpan bytes, const fs::path& name) {
  ByteReader in(bytes, name);
  in.Skip(4, "RIFF");
  const uint32_t riff_size = in.U32LE("RIFF size");
  if (riff_size < 4 || uint64_t{riff_size} + 8 > bytes.size()) {
    in.Fail("truncated: RIFF header declares " +
            std::to_string(riff_size + 8ull) + " bytes, file has " +
            std::to_string(bytes.size()));
  }
  in.Skip(4, "WEBP tag");
  ImageHeader h;
  h.codec = ImageCodec::kWebp;
  h.bit_depth = 8;
  ByteSpan fourcc = in.Take(4, "WebP chunk");
  const std::string chunk(fourcc.begin(), fourcc.end());
  const uint32_t chunk_size = in.U32LE("WebP chunk size");
  ByteSpan data = in.Take(chunk_size, "WebP chunk '" + chunk + "'");
  ByteReader c(data, name);
  if (chunk == "VP8 ") {
    c.Skip(6, "VP8 frame tag");
    h.width = c.U16LE("VP8 width") & 0x3fff;
    h.height = c.U16LE("VP8 height") & 0x3fff;
    h.channels = 3;
  } else if (chunk == "VP8L") {
    if (c.U8("VP8L signature") != 0x2f) in.Fail("corrupt WebP: VP8L signature");
    const uint32_t bits = c.U32LE("VP8L size");
    h.width = static_cast<int>((bits & 0x3fff) + 1);
    h.height = static_cast<int>(((bits >> 14) & 0x3fff) + 1);
    h.channels = (bits >> 28) & 1 ? 4 : 3;
  } else if (chunk == "VP8X") {
    const uint8_t flags = c.U8("VP8X flags");
    c.Skip(3, "VP8X reserved");
    ByteSpan w = c.Take(3, "VP8X width");
    ByteSpan hh = c.Take(3, "VP8X height");
    h.width = static_cast<int>((w[0] | (w[1] << 8) | (w[2] << 16)) + 1);
    h.height = static_cast<int>((hh[0] | (hh[1] << 8) | (hh[2] << 16)) + 1);
    h.channels = (flags & 0x10) ? 4 : 3;
  } else {
    in.Fail("corrupt WebP: unknown first chunk '" + chunk + "'");
  }
  CheckDecodedSize(name, h, bytes.size());
  return h;
}

}  // namespace

std::string_view ImageCodecName(ImageCodec codec) {
  switch (codec) {
    case ImageCodec::kPng:
      return "PNG";
    case ImageCodec::kJpeg:
      return "JPEG";
    case ImageCodec::kPnm:
      return "PNM";
    case ImageCodec::kWebp:
      return "WebP";
  }
  return "?";
}

ImageCodec DetectImageCodec(ByteSpan bytes, const fs::path& name) {
  if (bytes.empty()) throw FileError(name, "empty file, expected an image");
  if (bytes.size() >= 8 &&
      std::equal(kPngSignature.begin(), kPngSignature.end(), bytes.begin())) {
    return ImageCodec::kPng;
  }
  if (bytes.size() >= 3 && bytes[0] == 0xff && bytes[1] == 0xd8 &&
      bytes[2] == 0xff) {
    return ImageCodec::kJpeg;
  }
  if (bytes.size() >= 3 && bytes[0] == 'P' &&
      (bytes[1] == '5' || bytes[1] == '6') && IsSpace(bytes[2])) {
    return ImageCodec::kPnm;
  }
  if (bytes.size() >= 12 &&
      std::equal(bytes.begin(), bytes.begin() + 4, "RIFF") &&
      std::equal(bytes.begin() + 8, bytes.begin() + 12, "WEBP")) {
    return ImageCodec::kWebp;
  }
  throw FileError(name,
                  "bad magic: not a PNG, JPEG, binary PPM/PGM or WebP image");
}

ImageHeader ReadCheckedImageHeader(ByteSpan bytes, const fs::path& name) {
  if (DetectImageCodec(bytes, name) != ImageCodec::kPng) {
    return CheckImage(bytes, name);
  }
  // Signature, IHDR length and type, then the 13 bytes of IHDR.
  ByteReader in(bytes, name);
  in.Skip(8, "PNG signature");
  const uint32_t length = in.U32BE("PNG chunk length");
  const ByteSpan type = in.Take(4, "PNG chunk type");
  if (length != 13 || !std::equal(type.begin(), type.end(), "IHDR")) {
    in.Fail("corrupt PNG: first chunk must be a 13-byte IHDR");
  }
  return ParsePngIhdr(in.Take(13, "PNG chunk 'IHDR'"), name);
}

ImageHeader CheckImage(ByteSpan bytes, const fs::path& name) {
  switch (DetectImageCodec(bytes, name)) {
    case ImageCodec::kPng:
      return CheckPng(bytes, name);
    case ImageCodec::kJpeg:
      return CheckJpeg(bytes, name);
    case ImageCodec::kPnm:
      return CheckPnm(bytes, name);
    case ImageCodec::kWebp:
      return CheckWebp(bytes, name);
  }
  throw FileError(name, "unsupported image codec");
}

ImageHeader CheckStorablePpm(ByteSpan bytes, const fs::path& name) {
  if (DetectImageCodec(bytes, name) != ImageCodec::kPnm || bytes[1] != '6') {
    throw FileError(name, "not a binary PPM (P6)");
  }
  const PnmLayout ppm = ParsePnm(bytes, name);
  if (ppm.maxval != 255) {
    throw FileError(name,
                    "PPM maxval " + std::to_string(ppm.maxval) +
                        ": only 8-bit PPM (maxval 255) is stored as "
                        "it is");
  }
  if (ppm.after_header != ppm.payload) {
    throw FileError(name,
                    std::to_string(ppm.after_header - ppm.payload) +
                        " bytes after the " + std::to_string(ppm.payload) +
                        "-byte PPM payload the header declares");
  }
  return ppm.header;
}

namespace {

// Red and blue exchanged in place (3 or 4 channels of T). A plain loop:
// cv::cvtColor would run on OpenCV's own TBB arena and start its worker
// threads, which a forking Python DataLoader must not inherit.
template <typename T>
void SwapRedBlue(cv::Mat& image) {
  const int channels = image.channels();
  for (int y = 0; y < image.rows; ++y) {
    T* row = image.ptr<T>(y);
    for (int x = 0; x < image.cols; ++x) {
      std::swap(row[x * channels], row[x * channels + 2]);
    }
  }
}

void ToChannelOrder(cv::Mat& image, ChannelOrder order) {
  if (order == ChannelOrder::kBgr || image.channels() < 3) return;
  if (image.depth() == CV_16U) {
    SwapRedBlue<uint16_t>(image);
  } else {
    SwapRedBlue<uint8_t>(image);
  }
}

// An 8-bit binary PPM / PGM (maxval 255) where cv::imdecode returns the
// stored samples: P6 unchanged or colour, P5 unchanged or greyscale. The
// payload is RGB as stored, so an RGB caller gets a copy of each row. A
// header with a comment goes to OpenCV (which ends a comment at '\r' too).
std::optional<cv::Mat> DecodePnmDirect(ByteSpan bytes,
                                       const fs::path& name,
                                       int flags,
                                       ChannelOrder order) {
  const PnmLayout pnm = ParsePnm(bytes, name);
  const int channels = pnm.header.channels;
  const int same_flags =
      channels == 3 ? cv::IMREAD_COLOR : cv::IMREAD_GRAYSCALE;
  if (pnm.maxval != 255 ||
      (flags != cv::IMREAD_UNCHANGED && flags != same_flags)) {
    return std::nullopt;
  }
  const int width = pnm.header.width;
  const size_t row_bytes = static_cast<size_t>(width) * channels;
  const size_t header_size = bytes.size() - pnm.after_header;
  if (std::memchr(bytes.data(), '#', header_size) != nullptr) {
    return std::nullopt;
  }
  const uint8_t* in = bytes.data() + header_size;
  cv::Mat image(pnm.header.height, width, CV_8UC(channels));
  for (int y = 0; y < image.rows; ++y, in += row_bytes) {
    uint8_t* out = image.ptr<uint8_t>(y);
    if (channels == 1 || order == ChannelOrder::kRgb) {
      std::memcpy(out, in, row_bytes);
      continue;
    }
    for (int x = 0; x < width; ++x) {
      out[3 * x] = in[3 * x + 2];
      out[3 * x + 1] = in[3 * x + 1];
      out[3 * x + 2] = in[3 * x];
    }
  }
  return image;
}

std::optional<cv::Mat> DecodeDirect(const ImageHeader& header,
                                    ByteSpan bytes,
                                    const fs::path& name,
                                    int flags,
                                    ChannelOrder order) {
  switch (header.codec) {
    case ImageCodec::kPng:
      return DecodePngDirect(bytes, flags, order);
    case ImageCodec::kJpeg:
      return DecodeJpegDirect(bytes, name, flags, order);
    case ImageCodec::kPnm:
      return DecodePnmDirect(bytes, name, flags, order);
    default:
      return std::nullopt;
  }
}

cv::Mat DecodeWithOpenCv(const ImageHeader& header,
                         ByteSpan bytes,
                         const fs::path& name,
                         int flags) {
  cv::Mat image;
  try {
    const cv::Mat buffer(1,
                         static_cast<int>(bytes.size()),
                         CV_8UC1,
                         const_cast<uint8_t*>(bytes.data()));
    image = cv::imdecode(buffer, flags);
  } catch (const cv::Exception& e) {
    throw FileError(name,
                    std::string(ImageCodecName(header.codec)) +
                        " decoder failed: " + e.what());
  }
  if (image.empty()) {
    throw FileError(name,
                    std::string(ImageCodecName(header.codec)) +
                        " decoder failed (corrupt image data)");
  }
  return image;
}

}  // namespace

cv::Mat DecodeImage(ByteSpan bytes,
                    const fs::path& name,
                    int flags,
                    ChannelOrder order) {
  const ImageHeader header = CheckImage(bytes, name);
  cv::Mat image;
  if (std::optional<cv::Mat> direct =
          DecodeDirect(header, bytes, name, flags, order)) {
    image = *std::move(direct);
  } else {
    image = DecodeWithOpenCv(header, bytes, name, flags);
    ToChannelOrder(image, order);
  }
  if (image.cols != header.width || image.rows != header.height) {
    throw FileError(name, "decoded size differs from the header");
  }
  return image;
}

cv::Mat ReadImage(const fs::path& path, int flags, ChannelOrder order) {
  const Bytes bytes = ReadFileBytes(path);
  return DecodeImage(bytes, path, flags, order);
}

Bytes EncodePng(const cv::Mat& image, int compression_level) {
  if (image.empty() || (image.depth() != CV_8U && image.depth() != CV_16U) ||
      (image.channels() != 1 && image.channels() != 3 &&
       image.channels() != 4)) {
    throw std::invalid_argument(
        "EncodePng needs CV_8U/CV_16U with 1, 3 or 4 channels");
  }
  std::vector<uchar> buffer;
  const std::vector<int> params = {cv::IMWRITE_PNG_COMPRESSION,
                                   compression_level};
  if (!cv::imencode(".png", image, buffer, params)) {
    throw std::runtime_error("PNG encoding failed");
  }
  return Bytes(buffer.begin(), buffer.end());
}

namespace {

void AppendPngChunk(Bytes& out, const char (&type)[5], ByteSpan data) {
  AppendU32BE(out, static_cast<uint32_t>(data.size()));
  const size_t type_offset = out.size();
  out.insert(out.end(), type, type + 4);
  out.insert(out.end(), data.begin(), data.end());
  AppendU32BE(out, Crc32(ByteSpan(out.data() + type_offset, 4 + data.size())));
}

// Written here rather than through cv::imencode: libpng's adaptive filter
// search was most of the encoding time, and these bytes must not change with
// the OpenCV build. One IDAT of filter-0 rows, zlib level 1 + Z_RLE.
Bytes DeflateMaskPng(const cv::Mat& mask) {
  z_stream z{};
  if (deflateInit2(&z, 1, Z_DEFLATED, 15, 8, Z_RLE) != Z_OK) {
    throw std::runtime_error("EncodeMaskPng: deflateInit2 failed");
  }
  const size_t raw = static_cast<size_t>(mask.rows) * (mask.cols + 1);
  Bytes idat(deflateBound(&z, static_cast<uLong>(raw)));
  z.next_out = idat.data();
  z.avail_out = static_cast<uInt>(idat.size());
  // deflateBound covers the whole stream, so every call finds room and the
  // last one must end it.
  const uint8_t filter_none = 0;
  int status = Z_OK;
  for (int y = 0; y < mask.rows && status == Z_OK; ++y) {
    z.next_in = const_cast<uint8_t*>(&filter_none);
    z.avail_in = 1;
    status = deflate(&z, Z_NO_FLUSH);
    if (status != Z_OK) break;
    z.next_in = const_cast<uint8_t*>(mask.ptr<uint8_t>(y));
    z.avail_in = static_cast<uInt>(mask.cols);
    status = deflate(&z, y + 1 == mask.rows ? Z_FINISH : Z_NO_FLUSH);
  }
  const size_t written = z.total_out;
  deflateEnd(&z);
  if (status != Z_STREAM_END) {
    throw std::runtime_error("EncodeMaskPng: deflate failed (status " +
                             std::to_string(status) + ")");
  }
  idat.resize(written);

  Bytes ihdr;
  AppendU32BE(ihdr, static_cast<uint32_t>(mask.cols));
  AppendU32BE(ihdr, static_cast<uint32_t>(mask.rows));
  // 8-bit greyscale, deflate, adaptive filtering method 0, no interlace.
  ihdr.insert(ihdr.end(), {8, 0, 0, 0, 0});
  Bytes out(kPngSignature.begin(), kPngSignature.end());
  out.reserve(out.size() + 3 * 12 + ihdr.size() + idat.size());
  AppendPngChunk(out, "IHDR", ihdr);
  AppendPngChunk(out, "IDAT", idat);
  AppendPngChunk(out, "IEND", {});
  return out;
}

// Whether every pixel is kValid: an AND over each row, which vectorises.
bool AllValid(const cv::Mat& mask) {
  for (int y = 0; y < mask.rows; ++y) {
    const uint8_t* row = mask.ptr<uint8_t>(y);
    uint8_t all = kValid;
    for (int x = 0; x < mask.cols; ++x) all &= row[x];
    if (all != kValid) return false;
  }
  return true;
}

}  // namespace

// Dense ground truth (the flow of most synthetic datasets) gives masks valid
// at every pixel, whose PNG is the same for every mask of one size:
// deflating it costs ~0.5 ms at 960x540, about 5 % of such a sample's
// conversion, so it is encoded once per size and its bytes kept. A run
// meets few sizes; past kMaxKeptSizes they are encoded each time.
Bytes EncodeMaskPng(const cv::Mat& mask) {
  if (mask.empty() || mask.type() != CV_8UC1) {
    throw std::invalid_argument("EncodeMaskPng needs a non-empty CV_8UC1 mask");
  }
  if (!AllValid(mask)) return DeflateMaskPng(mask);
  constexpr size_t kMaxKeptSizes = 64;
  static std::mutex mutex;
  static std::map<std::pair<int, int>, Bytes> all_valid;
  const std::lock_guard<std::mutex> lock(mutex);
  const auto size = std::make_pair(mask.cols, mask.rows);
  if (const auto kept = all_valid.find(size); kept != all_valid.end()) {
    return kept->second;
  }
  Bytes png = DeflateMaskPng(mask);
  if (all_valid.size() < kMaxKeptSizes) all_valid.emplace(size, png);
  return png;
}

void WritePng(const fs::path& path,
              const cv::Mat& image,
              int compression_level) {
  WriteFileBytes(path, EncodePng(image, compression_level));
}

Bytes EncodePnm(const cv::Mat& image) {
  if (image.empty() || (image.depth() != CV_8U && image.depth() != CV_16U) ||
      (image.channels() != 1 && image.channels() != 3)) {
    throw std::invalid_argument(
        "EncodePnm needs CV_8U/CV_16U with 1 or 3 channels");
  }
  const bool wide = image.depth() == CV_16U;
  Bytes out;
  AppendString(out,
               std::string(image.channels() == 3 ? "P6" : "P5") + "\n" +
                   std::to_string(image.cols) + " " +
                   std::to_string(image.rows) + "\n" +
                   (wide ? "65535" : "255") + "\n");
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) {
      for (int c = image.channels() - 1; c >= 0; --c) {  // BGR -> RGB
        const int ch = image.channels() == 3 ? c : 0;
        if (wide) {
          const uint16_t v = image.ptr<uint16_t>(y)[x * image.channels() + ch];
          out.push_back(static_cast<uint8_t>(v >> 8));  // PNM is big-endian
          out.push_back(static_cast<uint8_t>(v));
        } else {
          out.push_back(image.ptr<uint8_t>(y)[x * image.channels() + ch]);
        }
        if (image.channels() == 1) break;
      }
    }
  }
  return out;
}

}  // namespace panconvert
