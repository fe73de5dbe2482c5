#include "formats/png_decode.h"

#include "formats/image.h"
#include "formats/png_decode_internal.h"
#include "formats/test_util.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cstdlib>
#include <random>
#include <zlib.h>

namespace panconvert {
namespace {

// The specification's Paeth predictor (PNG 1.2, section 6.6).
int SpecPaeth(int a, int b, int c) {
  const int p = a + b - c;
  const int pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
  if (pa <= pb && pa <= pc) return a;
  if (pb <= pc) return b;
  return c;
}

TEST(PngDecode, PaethEqualsTheSpecificationForAllInputs) {
  int mismatches = 0;
  for (int a = 0; a < 256; ++a) {
    for (int b = 0; b < 256; ++b) {
      for (int c = 0; c < 256; ++c) {
        mismatches += internal::PngPaeth(a, b, c) != SpecPaeth(a, b, c);
      }
    }
  }
  EXPECT_EQ(mismatches, 0);
}

cv::Mat RandomImage(int rows, int cols, int type, uint32_t seed) {
  cv::Mat m(rows, cols, type);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, CV_MAT_DEPTH(type) == CV_16U ? 65536 : 256);
  // Smooth runs as well, so that every filter type wins somewhere.
  for (int y = 0; y < rows / 2; ++y) {
    m.row(y).setTo(cv::Scalar::all(y * 7 % 256));
  }
  return m;
}

void ExpectSame(const cv::Mat& a, const cv::Mat& b, const std::string& what) {
  ASSERT_EQ(a.type(), b.type()) << what;
  ASSERT_EQ(a.size(), b.size()) << what;
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0) << what;
}

ByteSpan Span(const std::vector<uchar>& v) { return {v.data(), v.size()}; }

// libpng's encoder through OpenCV (adaptive filters, all five types) at
// every channel count, both depths, odd sizes and each zlib strategy: the
// direct decoder returns what cv::imdecode returns.
TEST(PngDecode, MatchesOpenCvOnOpenCvEncodedImages) {
  int decoded = 0;
  for (const int depth : {CV_8U, CV_16U}) {
    for (const int channels : {1, 3, 4}) {
      for (const cv::Size size : {cv::Size(1, 1),
                                  cv::Size(1, 9),
                                  cv::Size(13, 1),
                                  cv::Size(37, 23),
                                  cv::Size(640, 48)}) {
        for (const int strategy : {cv::IMWRITE_PNG_STRATEGY_DEFAULT,
                                   cv::IMWRITE_PNG_STRATEGY_FILTERED,
                                   cv::IMWRITE_PNG_STRATEGY_RLE}) {
          const cv::Mat image = RandomImage(size.height,
                                            size.width,
                                            CV_MAKETYPE(depth, channels),
                                            static_cast<uint32_t>(decoded + 1));
          std::vector<uchar> png;
          ASSERT_TRUE(cv::imencode(".png",
                                   image,
                                   png,
                                   {cv::IMWRITE_PNG_COMPRESSION,
                                    6,
                                    cv::IMWRITE_PNG_STRATEGY,
                                    strategy}));
          const std::string what = cv::typeToString(image.type()) + " " +
                                   std::to_string(size.width) + "x" +
                                   std::to_string(size.height);
          const std::optional<cv::Mat> direct = DecodePngDirect(Span(png), -1);
          const cv::Mat reference = cv::imdecode(png, cv::IMREAD_UNCHANGED);
          ExpectSame(reference, image, what);
          // libpng shrinks the zlib window of small images; those go to
          // OpenCV (checked below), the others must be decoded here.
          if (size.area() >= 1000) {
            ASSERT_TRUE(direct.has_value()) << what;
          }
          if (direct) {
            ExpectSame(*direct, reference, what);
            ++decoded;
          }
          EXPECT_TRUE(cv::norm(DecodeImage(Span(png), "x.png"),
                               image,
                               cv::NORM_INF) == 0.0)
              << what;
        }
      }
    }
  }
  EXPECT_GE(decoded, 18);
}

// PNG writer for the tests: one filter type for every row (5 = cycle through
// all), the zlib stream split over `idat_parts` IDAT chunks, and extra chunks
// inserted before the first IDAT.
struct PngSpec {
  int width = 0, height = 0, bit_depth = 8, colour_type = 2;
  int interlace = 0;
  int filter = 5;
  int idat_parts = 1;
  int window_bits = 15;
  std::vector<std::pair<std::string, std::string>> extra_chunks;
};

void AppendChunk(std::vector<uchar>& out,
                 const std::string& type,
                 const std::vector<uchar>& data) {
  AppendU32BE(out, static_cast<uint32_t>(data.size()));
  std::vector<uchar> body(type.begin(), type.end());
  body.insert(body.end(), data.begin(), data.end());
  out.insert(out.end(), body.begin(), body.end());
  AppendU32BE(out, static_cast<uint32_t>(crc32(0, body.data(), body.size())));
}

// `samples`: rows of big-endian sample bytes in PNG order (RGB(A)).
std::vector<uchar> WritePngForTest(const PngSpec& spec,
                                   const std::vector<uchar>& samples) {
  const int channels = spec.colour_type == 0   ? 1
                       : spec.colour_type == 2 ? 3
                       : spec.colour_type == 4 ? 2
                       : spec.colour_type == 6 ? 4
                                               : 1;
  const int bpp = channels * spec.bit_depth / 8;
  const size_t n = static_cast<size_t>(spec.width) * bpp;
  std::vector<uchar> filtered;
  std::vector<uchar> zeros(n, 0);
  for (int y = 0; y < spec.height; ++y) {
    const uchar* row = samples.data() + y * n;
    const uchar* prior = y > 0 ? samples.data() + (y - 1) * n : zeros.data();
    const int type = spec.filter == 5 ? y % 5 : spec.filter;
    filtered.push_back(static_cast<uchar>(type));
    for (size_t i = 0; i < n; ++i) {
      const int a = i >= static_cast<size_t>(bpp) ? row[i - bpp] : 0;
      const int b = prior[i];
      const int c = i >= static_cast<size_t>(bpp) ? prior[i - bpp] : 0;
      const int predicted = type == 0   ? 0
                            : type == 1 ? a
                            : type == 2 ? b
                            : type == 3 ? (a + b) / 2
                                        : SpecPaeth(a, b, c);
      filtered.push_back(static_cast<uchar>(row[i] - predicted));
    }
  }
  z_stream z{};
  deflateInit2(&z, 6, Z_DEFLATED, spec.window_bits, 8, Z_DEFAULT_STRATEGY);
  std::vector<uchar> stream(deflateBound(&z, filtered.size()));
  z.next_in = filtered.data();
  z.avail_in = static_cast<uInt>(filtered.size());
  z.next_out = stream.data();
  z.avail_out = static_cast<uInt>(stream.size());
  EXPECT_EQ(deflate(&z, Z_FINISH), Z_STREAM_END);
  stream.resize(z.total_out);
  deflateEnd(&z);

  std::vector<uchar> out = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  std::vector<uchar> ihdr;
  AppendU32BE(ihdr, spec.width);
  AppendU32BE(ihdr, spec.height);
  ihdr.insert(ihdr.end(),
              {static_cast<uchar>(spec.bit_depth),
               static_cast<uchar>(spec.colour_type),
               0,
               0,
               static_cast<uchar>(spec.interlace)});
  AppendChunk(out, "IHDR", ihdr);
  for (const auto& [type, data] : spec.extra_chunks) {
    AppendChunk(out, type, std::vector<uchar>(data.begin(), data.end()));
  }
  const size_t part = stream.size() / spec.idat_parts + 1;
  for (size_t at = 0; at < stream.size(); at += part) {
    AppendChunk(out,
                "IDAT",
                std::vector<uchar>(
                    stream.begin() + at,
                    stream.begin() + std::min(stream.size(), at + part)));
  }
  AppendChunk(out, "IEND", {});
  return out;
}

std::vector<uchar> RandomSamples(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<uchar> v(n);
  for (size_t i = 0; i < n; ++i) {
    // Mostly a gradient with noise: the predictors' differences vary.
    v[i] = static_cast<uchar>((i / 7) + (rng() % 23));
  }
  return v;
}

// Each filter type alone, and all of them in turn, at every supported pixel
// size (1, 2, 3, 4, 6, 8 bytes), in one or several IDAT chunks, with inert
// ancillary chunks: identical to cv::imdecode, for each flag that applies.
TEST(PngDecode, EveryFilterTypeAndPixelSize) {
  for (const auto& [bit_depth, colour_type] : std::vector<std::pair<int, int>>{
           {8, 0}, {16, 0}, {8, 2}, {16, 2}, {8, 6}, {16, 6}}) {
    for (int filter = 0; filter <= 5; ++filter) {
      PngSpec spec;
      spec.width = 61;
      spec.height = 40;
      spec.bit_depth = bit_depth;
      spec.colour_type = colour_type;
      spec.filter = filter;
      spec.idat_parts = filter % 2 == 0 ? 1 : 3;
      spec.extra_chunks = {{"gAMA", std::string("\0\0\xb1\x8f", 4)},
                           {"tEXt", std::string("Comment\0x", 9)}};
      const int channels = colour_type == 0 ? 1 : colour_type == 2 ? 3 : 4;
      const std::vector<uchar> png = WritePngForTest(
          spec,
          RandomSamples(61 * 40 * channels * bit_depth / 8,
                        static_cast<uint32_t>(filter * 10 + colour_type)));
      const std::string what = "depth " + std::to_string(bit_depth) +
                               " colour " + std::to_string(colour_type) +
                               " filter " + std::to_string(filter);
      const std::optional<cv::Mat> direct = DecodePngDirect(Span(png), -1);
      ASSERT_TRUE(direct.has_value()) << what;
      ExpectSame(*direct, cv::imdecode(png, cv::IMREAD_UNCHANGED), what);
      const int same_flag = colour_type == 0   ? cv::IMREAD_GRAYSCALE
                            : colour_type == 2 ? cv::IMREAD_COLOR
                                               : -2;
      if (bit_depth == 8 && same_flag != -2) {
        const std::optional<cv::Mat> as_flag =
            DecodePngDirect(Span(png), same_flag);
        ASSERT_TRUE(as_flag.has_value()) << what;
        ExpectSame(*as_flag, cv::imdecode(png, same_flag), what);
      }
    }
  }
}

// What the direct decoder leaves to OpenCV, and DecodeImage still decodes
// (or rejects) as OpenCV does.
TEST(PngDecode, LeavesTheRestToOpenCv) {
  PngSpec base;
  base.width = 50;
  base.height = 30;
  const std::vector<uchar> samples = RandomSamples(50 * 30 * 3, 7);
  auto expect_fallback = [&](const PngSpec& spec,
                             const std::string& what,
                             int flags = -1) {
    const std::vector<uchar> png = WritePngForTest(spec, samples);
    EXPECT_FALSE(DecodePngDirect(Span(png), flags).has_value()) << what;
    const cv::Mat reference = cv::imdecode(png, flags);
    if (reference.empty()) {
      EXPECT_THROW(DecodeImage(Span(png), "f.png", flags), FileError) << what;
    } else {
      ExpectSame(DecodeImage(Span(png), "f.png", flags), reference, what);
    }
  };
  PngSpec trns = base;
  trns.extra_chunks = {{"tRNS", std::string("\0\1\0\2\0\3", 6)}};
  expect_fallback(trns, "tRNS");
  PngSpec unknown = base;
  unknown.extra_chunks = {{"abCd", "x"}};
  expect_fallback(unknown, "unknown ancillary chunk");
  PngSpec small_window = base;
  small_window.window_bits = 9;
  expect_fallback(small_window, "512-byte zlib window");
  expect_fallback(base, "IMREAD_GRAYSCALE of colour", cv::IMREAD_GRAYSCALE);
  expect_fallback(base, "IMREAD_ANYCOLOR", cv::IMREAD_ANYCOLOR);
  PngSpec grey_alpha = base;
  grey_alpha.colour_type = 4;
  grey_alpha.width = 75;  // the same sample bytes as 2-byte pixels
  expect_fallback(grey_alpha, "grey + alpha");
  PngSpec bad_filter = base;
  bad_filter.filter = 7;
  expect_fallback(bad_filter, "filter type 7");
  // A stream that inflates to fewer bytes than the image.
  PngSpec short_image = base;
  const std::vector<uchar> png = WritePngForTest(short_image, samples);
  std::vector<uchar> taller = png;
  taller[8 + 8 + 7] = 31;  // IHDR height 30 -> 31
  const uint32_t crc = static_cast<uint32_t>(crc32(0, &taller[12], 17));
  for (int i = 0; i < 4; ++i) taller[29 + i] = crc >> (24 - 8 * i);
  EXPECT_FALSE(DecodePngDirect(Span(taller), -1).has_value());
  EXPECT_THROW(DecodeImage(Span(taller), "taller.png"), FileError);
}

// The wavefront unfilterer (AVX2, 15 rows at once) against the row loop on
// random rows: every filter type mixed row by row, every pixel size, widths
// across the 16-byte blocks and the 15-row batches' edges, heights that
// leave partial batches. Random bytes reach every branch of Paeth.
TEST(PngDecode, WavefrontUnfilterEqualsTheRowLoop) {
#if defined(__x86_64__)
  if (!__builtin_cpu_supports("avx2")) {
    GTEST_SKIP() << "the processor has no AVX2: the wavefront does not run";
  }
#else
  GTEST_SKIP() << "not x86-64: the wavefront is not built";
#endif
  std::mt19937 random(11);
  int compared = 0;
  for (const int bpp : {1, 2, 3, 4, 6, 8}) {
    for (const int width : {1, 2, 3, 7, 15, 16, 17, 31, 33, 100, 641}) {
      for (const int height : {1, 2, 14, 15, 16, 31, 47}) {
        const size_t stride = 1 + static_cast<size_t>(width) * bpp;
        std::vector<uint8_t> rows(stride * height);
        for (size_t i = 0; i < rows.size(); ++i) rows[i] = random() & 0xff;
        for (int y = 0; y < height; ++y) rows[y * stride] = random() % 5;
        const auto expected = internal::UnfilterPng(
            internal::PngUnfilter::kRowLoop, bpp, rows, height);
        const auto actual = internal::UnfilterPng(
            internal::PngUnfilter::kWavefront, bpp, rows, height);
        ASSERT_TRUE(expected.has_value());
        ASSERT_TRUE(actual.has_value());
        ASSERT_EQ(*actual, *expected)
            << "bpp " << bpp << ", " << width << "x" << height;
        ++compared;
      }
    }
  }
  EXPECT_EQ(compared, 6 * 11 * 7);
  // One filter type (every row the same), as most encoders write.
  for (int type = 0; type <= 4; ++type) {
    const int width = 640, height = 37, bpp = 2;
    const size_t stride = 1 + static_cast<size_t>(width) * bpp;
    std::vector<uint8_t> rows(stride * height);
    for (size_t i = 0; i < rows.size(); ++i) rows[i] = random() & 0xff;
    for (int y = 0; y < height; ++y) rows[y * stride] = type;
    const auto expected = internal::UnfilterPng(
        internal::PngUnfilter::kRowLoop, bpp, rows, height);
    EXPECT_EQ(internal::UnfilterPng(
                  internal::PngUnfilter::kWavefront, bpp, rows, height),
              expected)
        << "filter type " << type;
  }
  // A filter type above 4 is left to OpenCV (libpng reports it), with
  // either unfilterer.
  std::vector<uint8_t> bad(3 * 20, 1);
  bad[2 * 20] = 5;
  for (const internal::PngUnfilter unfilter :
       {internal::PngUnfilter::kRowLoop, internal::PngUnfilter::kWavefront}) {
    EXPECT_FALSE(internal::UnfilterPng(unfilter, 1, bad, 3).has_value());
  }
}

// Real dataset PNGs (16-bit KITTI flow and disparity, 8-bit images): the
// direct decoder takes them and gives cv::imdecode's Mat.
TEST(PngDecode, RealPngsMatchOpenCv) {
  const auto dir = testing::RealDataDir();
  if (!std::filesystem::exists(dir)) {
    GTEST_SKIP() << "../shared/realdata not found (folder absent)";
  }
  int checked = 0;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(dir)) {
    if (entry.path().extension() != ".png") continue;
    const Bytes bytes = ReadFileBytes(entry.path());
    const std::vector<uchar> png(bytes.begin(), bytes.end());
    const std::optional<cv::Mat> direct = DecodePngDirect(bytes, -1);
    if (!direct) continue;
    ExpectSame(*direct,
               cv::imdecode(png, cv::IMREAD_UNCHANGED),
               entry.path().string());
    ++checked;
  }
  EXPECT_GT(checked, 0);
  std::cout << "real PNGs decoded directly and checked: " << checked << "\n";
}

}  // namespace
}  // namespace panconvert
