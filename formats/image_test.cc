#include "formats/image.h"

#include "formats/test_util.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cstring>
#include <string>
#include <utility>
#include <vector>
#include <zlib.h>

namespace panconvert {
namespace {

using testing::ExpectFileError;

cv::Mat Pattern(int w, int h, int type) {
  cv::Mat m(h, w, type);
  cv::randu(m, 0, type == CV_16UC1 || type == CV_16UC3 ? 65535 : 255);
  return m;
}

bool SameBits(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() &&
         std::memcmp(a.data, b.data, a.total() * a.elemSize()) == 0;
}

Bytes EncodeJpeg(const cv::Mat& image) {
  std::vector<uchar> buffer;
  cv::imencode(".jpg", image, buffer, {cv::IMWRITE_JPEG_QUALITY, 90});
  return Bytes(buffer.begin(), buffer.end());
}

TEST(Image, PngRoundTripBitExact) {
  for (int type : {CV_8UC1, CV_8UC3, CV_8UC4, CV_16UC1, CV_16UC3}) {
    const cv::Mat image = Pattern(13, 7, type);
    const Bytes bytes = EncodePng(image);
    const ImageHeader h = CheckImage(bytes, "x.png");
    EXPECT_EQ(h.codec, ImageCodec::kPng);
    EXPECT_EQ(h.width, 13);
    EXPECT_EQ(h.height, 7);
    EXPECT_EQ(h.bit_depth, CV_MAT_DEPTH(type) == CV_16U ? 16 : 8);
    EXPECT_TRUE(SameBits(image, DecodeImage(bytes, "x.png")));
    EXPECT_EQ(EncodePng(image), bytes);  // deterministic
  }
}

// Our own mask encoder: libpng (through cv::imdecode) and CheckImage must
// read it back exactly, for masks of runs, of noise, of one row or column and
// of a row wider than zlib's window.
// The mask's IDAT is zlib's stream (level 1, Z_RLE) of the filter-0 rows
// deflated in one piece: fed row by row, the stream must not change.
void ExpectZlibsOwnStream(const cv::Mat& mask) {
  std::vector<uint8_t> rows;
  for (int y = 0; y < mask.rows; ++y) {
    rows.push_back(0);  // filter type None
    rows.insert(
        rows.end(), mask.ptr<uint8_t>(y), mask.ptr<uint8_t>(y) + mask.cols);
  }
  z_stream z{};
  ASSERT_EQ(deflateInit2(&z, 1, Z_DEFLATED, 15, 8, Z_RLE), Z_OK);
  std::vector<uint8_t> expected(deflateBound(&z, rows.size()));
  z.next_in = rows.data();
  z.avail_in = static_cast<uInt>(rows.size());
  z.next_out = expected.data();
  z.avail_out = static_cast<uInt>(expected.size());
  ASSERT_EQ(deflate(&z, Z_FINISH), Z_STREAM_END);
  expected.resize(z.total_out);
  deflateEnd(&z);
  const Bytes png = EncodeMaskPng(mask);
  // Signature (8), IHDR (12 + 13), then the IDAT chunk: length, type, data.
  const size_t idat = 8 + 25;
  ASSERT_GT(png.size(), idat + 8);
  const uint32_t length = (uint32_t{png[idat]} << 24) |
                          (uint32_t{png[idat + 1]} << 16) |
                          (uint32_t{png[idat + 2]} << 8) | png[idat + 3];
  ASSERT_EQ(std::memcmp(png.data() + idat + 4, "IDAT", 4), 0);
  ASSERT_EQ(length, expected.size());
  EXPECT_EQ(std::memcmp(png.data() + idat + 8, expected.data(), length), 0);
}

// Masks valid everywhere are deflated once per size and their bytes kept:
// the kept bytes too are zlib's stream, and one size's are never another's
// (131x97 after 97x131: the same pixel count).
TEST(Image, MaskPngIdatIsZlibsOwnStream) {
  cv::Mat mask(97, 131, CV_8UC1);
  cv::randu(mask, 0, 2);
  mask *= 255;
  mask(cv::Rect(10, 10, 80, 40)).setTo(255);
  ExpectZlibsOwnStream(mask);
  const cv::Mat valid(97, 131, CV_8UC1, cv::Scalar(255));
  const cv::Mat transposed(131, 97, CV_8UC1, cv::Scalar(255));
  for (const cv::Mat& all_valid : {valid, valid, transposed, valid}) {
    ExpectZlibsOwnStream(all_valid);
  }
  // One invalid pixel: not the kept bytes.
  cv::Mat almost = valid.clone();
  almost.at<uint8_t>(96, 130) = 0;
  ExpectZlibsOwnStream(almost);
  EXPECT_TRUE(SameBits(DecodeImage(EncodeMaskPng(almost), "mask.png"), almost));
}

TEST(Image, MaskPngDecodesExactlyAndIsDeterministic) {
  cv::Mat runs(540, 960, CV_8UC1, cv::Scalar(255));
  runs(cv::Rect(100, 50, 300, 200)).setTo(0);
  cv::Mat noise(37, 53, CV_8UC1);
  cv::randu(noise, 0, 2);
  noise *= 255;
  cv::Mat full_range = Pattern(33, 7, CV_8UC1);  // any byte values
  const cv::Mat one_row(1, 32768, CV_8UC1, cv::Scalar(255));
  const cv::Mat one_column(300, 1, CV_8UC1, cv::Scalar(0));
  for (const cv::Mat& mask : {runs, noise, full_range, one_row, one_column}) {
    const Bytes png = EncodeMaskPng(mask);
    const ImageHeader header = CheckImage(png, "mask.png");
    EXPECT_EQ(header.width, mask.cols);
    EXPECT_EQ(header.height, mask.rows);
    EXPECT_EQ(header.channels, 1);
    EXPECT_EQ(header.bit_depth, 8);
    EXPECT_TRUE(SameBits(DecodeImage(png, "mask.png"), mask));
    EXPECT_EQ(EncodeMaskPng(mask), png);
  }
  // Runs compress to almost nothing.
  EXPECT_LT(EncodeMaskPng(runs).size(), 4000u);
  EXPECT_THROW(EncodeMaskPng(cv::Mat()), std::invalid_argument);
  EXPECT_THROW(EncodeMaskPng(cv::Mat(2, 2, CV_16UC1)), std::invalid_argument);
  EXPECT_THROW(EncodeMaskPng(cv::Mat(2, 2, CV_8UC3)), std::invalid_argument);
}

TEST(Image, PnmRoundTripBitExact) {
  for (int type : {CV_8UC1, CV_8UC3, CV_16UC1, CV_16UC3}) {
    const cv::Mat image = Pattern(6, 5, type);
    const Bytes bytes = EncodePnm(image);
    EXPECT_EQ(CheckImage(bytes, "x.ppm").codec, ImageCodec::kPnm);
    EXPECT_TRUE(SameBits(image, DecodeImage(bytes, "x.ppm")));
  }
}

TEST(Image, OpenCvAloneAcceptsTruncatedJpegButWeReject) {
  const cv::Mat image = Pattern(64, 48, CV_8UC3);
  const Bytes jpeg = EncodeJpeg(image);
  EXPECT_EQ(CheckImage(jpeg, "x.jpg").width, 64);
  EXPECT_EQ(DecodeImage(jpeg, "x.jpg").size(), cv::Size(64, 48));
  const Bytes cut(jpeg.begin(), jpeg.begin() + jpeg.size() * 3 / 4);
  // The measured OpenCV behaviour that motivates the check: a full image.
  const cv::Mat opencv = cv::imdecode(cv::Mat(1,
                                              static_cast<int>(cut.size()),
                                              CV_8UC1,
                                              const_cast<uint8_t*>(cut.data())),
                                      cv::IMREAD_UNCHANGED);
  EXPECT_EQ(opencv.size(), cv::Size(64, 48));
  ExpectFileError([&] { DecodeImage(cut, "cut.jpg"); }, "cut.jpg", "truncated");
  for (size_t n : {size_t{2},
                   size_t{3},
                   size_t{20},
                   jpeg.size() / 2,
                   jpeg.size() - 2,
                   jpeg.size() - 1}) {
    const Bytes b(jpeg.begin(), jpeg.begin() + n);
    EXPECT_THROW(DecodeImage(b, "c.jpg"), FileError) << n;
  }
}

TEST(Image, TruncatedAndCorruptPng) {
  const Bytes png = EncodePng(Pattern(32, 32, CV_8UC3));
  for (size_t n : {size_t{8},
                   size_t{12},
                   size_t{33},
                   png.size() / 2,
                   png.size() - 4,
                   png.size() - 1}) {
    const Bytes b(png.begin(), png.begin() + n);
    ExpectFileError([&] { DecodeImage(b, "c.png"); }, "c.png", "truncated");
  }
  Bytes flipped = png;
  flipped[png.size() / 2] ^= 0x55;
  ExpectFileError(
      [&] { DecodeImage(flipped, "f.png"); }, "f.png", "CRC mismatch");
  Bytes magic = png;
  magic[1] = 'X';
  ExpectFileError([&] { DecodeImage(magic, "m.png"); }, "m.png", "bad magic");
}

TEST(Image, AbsurdPngSizeRefusedBeforeDecoding) {
  Bytes png = EncodePng(Pattern(4, 4, CV_8UC1));
  // IHDR width/height at bytes 16..23; patch and fix the CRC.
  const uint32_t big = 30000;
  for (int i = 0; i < 4; ++i) {
    png[16 + i] = static_cast<uint8_t>(big >> (24 - 8 * i));
    png[20 + i] = static_cast<uint8_t>(big >> (24 - 8 * i));
  }
  uint32_t crc = 0xffffffffu;
  for (size_t i = 12; i < 29; ++i) {
    crc ^= png[i];
    for (int k = 0; k < 8; ++k)
      crc = (crc & 1) ? 0xedb88320u ^ (crc >> 1) : crc >> 1;
  }
  crc ^= 0xffffffffu;
  for (int i = 0; i < 4; ++i)
    png[29 + i] = static_cast<uint8_t>(crc >> (24 - 8 * i));
  ExpectFileError(
      [&] { CheckImage(png, "big.png"); }, "big.png", "more than a file");
  const std::string pnm = "P6\n100000 100000\n255\n";
  ExpectFileError(
      [&] { CheckImage(AsBytes(pnm), "big.ppm"); }, "big.ppm", "outside 1..");
}

TEST(Image, PnmErrors) {
  const Bytes good = EncodePnm(Pattern(8, 8, CV_8UC3));
  const Bytes cut(good.begin(), good.end() - 1);
  ExpectFileError([&] { DecodeImage(cut, "c.ppm"); }, "c.ppm", "truncated");
  ExpectFileError([&] { DecodeImage(AsBytes("P6\n# x\n8 8\n0\n"), "z.ppm"); },
                  "z.ppm",
                  "maxval");
}

TEST(Image, StorablePpmIsExactlyAnEightBitP6) {
  const Bytes good = EncodePnm(Pattern(8, 6, CV_8UC3));
  const ImageHeader header = CheckStorablePpm(good, "a.ppm");
  EXPECT_EQ(header.width, 8);
  EXPECT_EQ(header.height, 6);
  EXPECT_EQ(header.channels, 3);
  // The real files' header, "P6 \n512 384 \n255\n", parses the same way.
  const auto with_header = [&](const std::string& header) {
    Bytes bytes(header.begin(), header.end());
    bytes.insert(bytes.end(), good.end() - 8 * 6 * 3, good.end());
    return bytes;
  };
  EXPECT_EQ(CheckStorablePpm(with_header("P6 \n8 6 \n255\n"), "s.ppm").width,
            8);

  Bytes trailing = good;
  trailing.push_back('\n');
  ExpectFileError([&] { CheckStorablePpm(trailing, "t.ppm"); },
                  "t.ppm",
                  "1 bytes after the 144-byte PPM payload");
  const Bytes cut(good.begin(), good.end() - 1);
  ExpectFileError(
      [&] { CheckStorablePpm(cut, "c.ppm"); }, "c.ppm", "truncated");
  ExpectFileError(
      [&] { CheckStorablePpm(EncodePnm(Pattern(8, 6, CV_16UC3)), "d.ppm"); },
      "d.ppm",
      "maxval 65535");
  ExpectFileError(
      [&] { CheckStorablePpm(with_header("P6\n8 6\n200\n"), "m.ppm"); },
      "m.ppm",
      "maxval 200");
  ExpectFileError(
      [&] { CheckStorablePpm(EncodePnm(Pattern(8, 6, CV_8UC1)), "g.pgm"); },
      "g.pgm",
      "not a binary PPM");
  ExpectFileError(
      [&] { CheckStorablePpm(EncodePng(Pattern(8, 6, CV_8UC3)), "p.png"); },
      "p.png",
      "not a binary PPM");
}

TEST(Image, EmptyMissingDirectory) {
  ExpectFileError(
      [&] { DecodeImage(Bytes{}, "e.png"); }, "e.png", "empty file");
  const auto dir = testing::TestDir();
  ExpectFileError(
      [&] { ReadImage(dir / "gone.png"); }, "gone.png", "no such file");
  ExpectFileError(
      [&] { ReadImage(dir); }, dir.filename().string(), "is a directory");
}

TEST(Image, WebpIfAvailable) {
  if (!cv::haveImageWriter(".webp"))
    GTEST_SKIP() << "OpenCV built without WebP";
  std::vector<uchar> buffer;
  const cv::Mat image = Pattern(20, 10, CV_8UC3);
  cv::imencode(".webp", image, buffer, {cv::IMWRITE_WEBP_QUALITY, 101});
  const Bytes webp(buffer.begin(), buffer.end());
  const ImageHeader h = CheckImage(webp, "x.webp");
  EXPECT_EQ(h.width, 20);
  EXPECT_EQ(h.height, 10);
  EXPECT_TRUE(SameBits(image, DecodeImage(webp, "x.webp")));  // lossless mode
  const Bytes cut(webp.begin(), webp.end() - 3);
  ExpectFileError([&] { DecodeImage(cut, "c.webp"); }, "c.webp", "truncated");
}

// Red and blue exchanged by hand (the RGB reference).
cv::Mat SwappedRedBlue(const cv::Mat& bgr) {
  if (bgr.channels() < 3) return bgr.clone();
  std::vector<cv::Mat> planes;
  cv::split(bgr, planes);
  std::swap(planes[0], planes[2]);
  cv::Mat rgb;
  cv::merge(planes, rgb);
  return rgb;
}

// Every codec and layout, through the direct decoders (PNG 8/16-bit grey,
// RGB, RGBA; JPEG grey and colour; 8-bit PPM / PGM) and through OpenCV
// (flags that change the samples, 16-bit or maxval-100 PPM, WebP): BGR is
// cv::imdecode's Mat, RGB the same with red and blue exchanged.
TEST(Image, ChannelOrderOfEveryDecodePath) {
  std::vector<std::pair<std::string, Bytes>> files;
  for (const int type :
       {CV_8UC1, CV_8UC3, CV_8UC4, CV_16UC1, CV_16UC3, CV_16UC4}) {
    files.emplace_back("png type " + std::to_string(type),
                       EncodePng(Pattern(13, 9, type)));
  }
  files.emplace_back("jpeg colour", EncodeJpeg(Pattern(13, 9, CV_8UC3)));
  files.emplace_back("jpeg grey", EncodeJpeg(Pattern(13, 9, CV_8UC1)));
  files.emplace_back("ppm", EncodePnm(Pattern(13, 9, CV_8UC3)));
  files.emplace_back("pgm", EncodePnm(Pattern(13, 9, CV_8UC1)));
  files.emplace_back("ppm 16-bit", EncodePnm(Pattern(13, 9, CV_16UC3)));
  const std::string header_100 = "P6\n2 1\n100\n";
  Bytes ppm_maxval_100(header_100.begin(), header_100.end());
  for (const uint8_t v : {0, 10, 50, 99, 100, 7}) ppm_maxval_100.push_back(v);
  files.emplace_back("ppm maxval 100", ppm_maxval_100);
  if (cv::haveImageWriter(".webp")) {
    std::vector<uchar> webp;
    cv::imencode(".webp", Pattern(13, 9, CV_8UC3), webp);
    files.emplace_back("webp", Bytes(webp.begin(), webp.end()));
  }
  for (const auto& [what, bytes] : files) {
    for (const int flags : {int{cv::IMREAD_UNCHANGED},
                            int{cv::IMREAD_COLOR},
                            int{cv::IMREAD_GRAYSCALE}}) {
      const cv::Mat reference =
          cv::imdecode(std::vector<uchar>(bytes.begin(), bytes.end()), flags);
      const std::string where = what + " flags " + std::to_string(flags);
      EXPECT_TRUE(SameBits(DecodeImage(bytes, "x", flags), reference)) << where;
      EXPECT_TRUE(SameBits(DecodeImage(bytes, "x", flags, ChannelOrder::kRgb),
                           SwappedRedBlue(reference)))
          << where;
    }
  }
}

// Sizes/modes as listed by SOURCES.md (Pillow, `file`) for each sample.
TEST(Image, RealSamples) {
  struct Case {
    const char* path;
    ImageCodec codec;
    int width, height, channels, bit_depth;
  };
  const Case cases[] = {
      {"flyingchairs/0000000-img0.ppm", ImageCodec::kPnm, 512, 384, 3, 8},
      {"sceneflow/RGB_cleanpass/left/A-0032-0006.png",
       ImageCodec::kPng,
       960,
       540,
       4,
       8},
      {"sceneflow/occlusion/left/A-0032-0006.png",
       ImageCodec::kPng,
       960,
       540,
       1,
       1},
      {"kitti2015/training/image_2/000046_10.png",
       ImageCodec::kPng,
       1242,
       375,
       3,
       8},
      {"middlebury2014/trainingQ/Motorcycle/mask0nocc.png",
       ImageCodec::kPng,
       741,
       497,
       1,
       8},
      {"tartanair/image_left/000380_left.png",
       ImageCodec::kPng,
       640,
       480,
       3,
       8},
  };
  int found = 0;
  for (const Case& c : cases) {
    const auto path = testing::RealDataDir() / c.path;
    if (!std::filesystem::exists(path)) continue;
    ++found;
    const Bytes bytes = ReadFileBytes(path);
    const ImageHeader h = CheckImage(bytes, path);
    EXPECT_EQ(h.codec, c.codec) << c.path;
    EXPECT_EQ(h.width, c.width) << c.path;
    EXPECT_EQ(h.height, c.height) << c.path;
    EXPECT_EQ(h.channels, c.channels) << c.path;
    EXPECT_EQ(h.bit_depth, c.bit_depth) << c.path;
    const cv::Mat image = DecodeImage(bytes, path);
    EXPECT_EQ(image.cols, c.width);
    // Truncating a real file by one byte is caught.
    const Bytes cut(bytes.begin(), bytes.end() - 1);
    EXPECT_THROW(DecodeImage(cut, path), FileError) << c.path;
  }
  if (found == 0)
    GTEST_SKIP() << "no real image samples under ../shared/realdata";
}

}  // namespace
}  // namespace panconvert
