#include "formats/png_decode.h"

#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cstring>
#include <memory>
#include <string_view>

namespace panconvert {

namespace {

// Ancillary chunks that libpng parses but OpenCV never applies to the
// samples (no gamma, colour management, background or significant-bit
// transforms are requested), so they cannot change the decoded image.
bool IsInertChunk(std::string_view type) {
  static constexpr std::string_view kInert[] = {"gAMA",
                                                "cHRM",
                                                "sRGB",
                                                "iCCP",
                                                "sBIT",
                                                "pHYs",
                                                "tEXt",
                                                "zTXt",
                                                "iTXt",
                                                "tIME",
                                                "bKGD",
                                                "hIST",
                                                "sPLT"};
  return std::find(std::begin(kInert), std::end(kInert), type) !=
         std::end(kInert);
}

// Paeth predictor (PNG specification, filter type 4) without absolute
// values of a: with d = b - c and t = a - c, pa = |d|, pb = |t|,
// pc = |t + d|. Mirrored by the sign of d (T = sign(d) t, D = |d|):
// pa <= pb and pa <= pc  <=>  T >= D or T <= -2D, and pb <= pc <=>
// 2T >= -D. The chain from the left byte a is then a subtraction, a sign
// change, compares and selects: 0.76 -> 0.59 ms for a 640x360 16-bit image.
// Equal to the specification's form for all 2^24 inputs (png_decode_test).
}  // namespace

namespace internal {
int PngPaeth(int a, int b, int c) {
  const int d = b - c;
  const int sign = d >> 31;  // 0 or -1
  const int abs_d = (d ^ sign) - sign;
  const int t = ((a - c) ^ sign) - sign;
  const int b_or_c = 2 * t >= -abs_d ? b : c;
  return ((t >= abs_d) | (t <= -2 * abs_d)) ? a : b_or_c;
}
}  // namespace internal

namespace {

// Undoes one row's filter in place. `prior` is the previous row after its
// own unfiltering (zeros for the first row); bpp = bytes per pixel.
template <int kBpp>
bool UnfilterRow(int type, uint8_t* row, const uint8_t* prior, size_t n) {
  switch (type) {
    case 0:
      return true;
    case 1:
      for (size_t i = kBpp; i < n; ++i) row[i] += row[i - kBpp];
      return true;
    case 2:
      for (size_t i = 0; i < n; ++i) row[i] += prior[i];
      return true;
    case 3:
      for (size_t i = 0; i < kBpp; ++i) row[i] += prior[i] >> 1;
      for (size_t i = kBpp; i < n; ++i) {
        row[i] += (row[i - kBpp] + prior[i]) >> 1;
      }
      return true;
    case 4:
      // Left and upper-left are 0 in the first pixel: Paeth gives b.
      for (size_t i = 0; i < kBpp; ++i) row[i] += prior[i];
      for (size_t i = kBpp; i < n; ++i) {
        row[i] += static_cast<uint8_t>(
            internal::PngPaeth(row[i - kBpp], prior[i], prior[i - kBpp]));
      }
      return true;
    default:
      return false;  // not a filter type: libpng's error to report
  }
}

template <int kBpp>
bool UnfilterImage(uint8_t* raw, size_t stride, int height) {
  const size_t n = stride - 1;
  const std::vector<uint8_t> zeros(n, 0);
  const uint8_t* prior = zeros.data();
  for (int y = 0; y < height; ++y) {
    uint8_t* line = raw + static_cast<size_t>(y) * stride;
    if (!UnfilterRow<kBpp>(line[0], line + 1, prior, n)) return false;
    prior = line + 1;
  }
  return true;
}

// One unfiltered row in OpenCV's layout: host-endian samples (PNG's are
// big-endian), BGR(A) channel order.
template <typename T>
T LoadSample(const uint8_t* p) {
  if constexpr (sizeof(T) == 1) {
    return *p;
  } else {
    return static_cast<T>((p[0] << 8) | p[1]);
  }
}

template <typename T>
void StoreRow(const uint8_t* line, int width, int channels, T* out) {
  constexpr size_t kSize = sizeof(T);
  if (channels == 1) {
    for (int x = 0; x < width; ++x) out[x] = LoadSample<T>(line + x * kSize);
    return;
  }
  const size_t c = static_cast<size_t>(channels);
  for (size_t x = 0; x < static_cast<size_t>(width); ++x) {
    const uint8_t* in = line + x * c * kSize;
    out[x * c + 0] = LoadSample<T>(in + 2 * kSize);
    out[x * c + 1] = LoadSample<T>(in + kSize);
    out[x * c + 2] = LoadSample<T>(in);
    if (c == 4) out[x * c + 3] = LoadSample<T>(in + 3 * kSize);
  }
}

bool Unfilter(int bpp, uint8_t* raw, size_t stride, int height) {
  switch (bpp) {
    case 1:
      return UnfilterImage<1>(raw, stride, height);
    case 2:
      return UnfilterImage<2>(raw, stride, height);
    case 3:
      return UnfilterImage<3>(raw, stride, height);
    case 4:
      return UnfilterImage<4>(raw, stride, height);
    case 6:
      return UnfilterImage<6>(raw, stride, height);
    case 8:
      return UnfilterImage<8>(raw, stride, height);
    default:
      return false;
  }
}

}  // namespace

std::optional<cv::Mat> DecodePngDirect(ByteSpan bytes, int flags) {
  // Walk the chunks: IHDR first, consecutive IDATs, IEND; the rest must be
  // inert. Lengths are checked against the buffer even though CheckImage
  // walked it already.
  size_t at = 8;
  int width = 0, height = 0, bit_depth = 0, colour_type = -1;
  std::vector<ByteSpan> idat;
  bool idat_ended = false;
  bool seen_iend = false;
  while (!seen_iend) {
    if (at > bytes.size() || bytes.size() - at < 12) return std::nullopt;
    const uint32_t length = LoadU32BE(bytes.data() + at);
    const std::string_view type(
        reinterpret_cast<const char*>(bytes.data() + at + 4), 4);
    if (length > bytes.size() - at - 12) return std::nullopt;
    const ByteSpan data = bytes.subspan(at + 8, length);
    at += 12 + size_t{length};
    if (colour_type < 0) {
      if (type != "IHDR" || length != 13) return std::nullopt;
      const uint32_t w = LoadU32BE(data.data());
      const uint32_t h = LoadU32BE(data.data() + 4);
      // Compression 0, filter method 0, no interlacing.
      if (w == 0 || h == 0 || w > (1u << 24) || h > (1u << 24) ||
          data[10] != 0 || data[11] != 0 || data[12] != 0) {
        return std::nullopt;
      }
      // cv::imdecode refuses images over 2^30 pixels (CV_IO_MAX_IMAGE_PIXELS):
      // leave them to it rather than allocate for them here.
      if (uint64_t{w} * h > (uint64_t{1} << 30)) return std::nullopt;
      width = static_cast<int>(w);
      height = static_cast<int>(h);
      bit_depth = data[8];
      colour_type = data[9];
      if ((bit_depth != 8 && bit_depth != 16) ||
          (colour_type != 0 && colour_type != 2 && colour_type != 6)) {
        return std::nullopt;
      }
      continue;
    }
    if (type == "IDAT") {
      if (idat_ended) return std::nullopt;
      idat.push_back(data);
      continue;
    }
    if (!idat.empty()) idat_ended = true;
    if (type == "IEND") {
      seen_iend = true;
    } else if (!IsInertChunk(type) && !(type == "PLTE" && colour_type != 0)) {
      return std::nullopt;  // tRNS, eXIf, unknown chunks: OpenCV decides
    }
  }
  if (idat.empty()) return std::nullopt;

  const int channels = colour_type == 0 ? 1 : colour_type == 2 ? 3 : 4;
  const bool unchanged = flags < 0;
  const bool same_as_unchanged =
      bit_depth == 8 && ((flags == cv::IMREAD_COLOR && channels == 3) ||
                         (flags == cv::IMREAD_GRAYSCALE && channels == 1));
  if (!unchanged && !same_as_unchanged) return std::nullopt;

  // The zlib stream: 32 KiB window, no preset dictionary. (zlib, inside
  // libpng, rejects distances beyond a smaller declared window, which
  // libdeflate would accept.)
  Bytes joined;
  ByteSpan stream = idat.front();
  if (idat.size() > 1) {
    size_t total = 0;
    for (const ByteSpan& part : idat) total += part.size();
    joined.reserve(total);
    for (const ByteSpan& part : idat) {
      joined.insert(joined.end(), part.begin(), part.end());
    }
    stream = joined;
  }
  if (stream.size() < 2 || stream[0] != 0x78 || (stream[1] & 0x20) != 0) {
    return std::nullopt;
  }
  const int bytes_per_sample = bit_depth / 8;
  const int bpp = channels * bytes_per_sample;
  const size_t stride = 1 + static_cast<size_t>(width) * bpp;
  // Every byte is written by the inflate: no zero fill.
  const size_t raw_size = stride * static_cast<size_t>(height);
  const std::unique_ptr<uint8_t[]> raw(new uint8_t[raw_size]);
  if (!InflateZlibExact(stream, raw.get(), raw_size)) return std::nullopt;
  if (!Unfilter(bpp, raw.get(), stride, height)) return std::nullopt;

  const int depth = bit_depth == 16 ? CV_16U : CV_8U;
  cv::Mat image(height, width, CV_MAKETYPE(depth, channels));
  for (int y = 0; y < height; ++y) {
    const uint8_t* line = raw.get() + static_cast<size_t>(y) * stride + 1;
    if (bit_depth == 16) {
      StoreRow<uint16_t>(line, width, channels, image.ptr<uint16_t>(y));
    } else {
      StoreRow<uint8_t>(line, width, channels, image.ptr<uint8_t>(y));
    }
  }
  return image;
}

}  // namespace panconvert
