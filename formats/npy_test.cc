#include "formats/npy.h"

#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <cstring>

namespace panconvert {
namespace {

using testing::ExpectFileError;

Array Sequence(DType dtype, std::vector<int64_t> shape) {
  Array a;
  a.dtype = dtype;
  a.shape = std::move(shape);
  a.data.resize(static_cast<size_t>(a.NumElements()) * DTypeSize(dtype));
  for (size_t i = 0; i < a.data.size(); ++i)
    a.data[i] = static_cast<uint8_t>(i * 7 + 1);
  return a;
}

// A .npy file with a custom header (what other writers may produce).
Bytes RawNpy(int major, const std::string& dict, const Bytes& data) {
  Bytes out = {0x93, 'N', 'U', 'M', 'P', 'Y', static_cast<uint8_t>(major), 0};
  std::string header = dict;
  header.push_back('\n');
  if (major == 1) {
    AppendU16LE(out, static_cast<uint16_t>(header.size()));
  } else {
    AppendU32LE(out, static_cast<uint32_t>(header.size()));
  }
  AppendString(out, header);
  out.insert(out.end(), data.begin(), data.end());
  return out;
}

TEST(Npy, RoundTripEveryDTypeBitExact) {
  for (DType dtype : {DType::kBool,
                      DType::kUInt8,
                      DType::kInt8,
                      DType::kUInt16,
                      DType::kInt16,
                      DType::kUInt32,
                      DType::kInt32,
                      DType::kUInt64,
                      DType::kInt64,
                      DType::kFloat16,
                      DType::kFloat32,
                      DType::kFloat64}) {
    Array a = Sequence(dtype, {3, 4, 2});
    if (dtype == DType::kBool) {
      for (uint8_t& b : a.data) b &= 1;
    }
    const Bytes bytes = EncodeNpy(a);
    EXPECT_EQ((bytes.size() - a.data.size()) % 64, 0u) << DTypeName(dtype);
    const Array back = ReadNpy(bytes, "a.npy");
    EXPECT_EQ(back.shape, a.shape);
    EXPECT_EQ(back.dtype, dtype);
    EXPECT_EQ(back.data, a.data);
    EXPECT_EQ(EncodeNpy(back), bytes);
  }
  for (std::vector<int64_t> shape : {std::vector<int64_t>{}, {5}, {0, 3}}) {
    const Array a = Sequence(DType::kFloat32, shape);
    EXPECT_EQ(ReadNpy(EncodeNpy(a), "s.npy").shape, shape);
  }
}

TEST(Npy, HeaderTextMatchesNumpy) {
  const Bytes bytes = EncodeNpy(Sequence(DType::kFloat32, {480, 640, 2}));
  const std::string header(bytes.begin() + 10, bytes.begin() + 128);
  EXPECT_EQ(
      header.substr(0, 66),
      "{'descr': '<f4', 'fortran_order': False, 'shape': (480, 640, 2), }");
  EXPECT_EQ(header.find_first_not_of(' ', 66), header.size() - 1);
  EXPECT_EQ(header.back(), '\n');
}

TEST(Npy, BigEndianFortranAndVersions) {
  // Shape (2, 3) int16 big-endian, Fortran order: stored column by column.
  Bytes data;
  const int16_t c_order[2][3] = {{1, 2, 3}, {-4, 5, 600}};
  for (int col = 0; col < 3; ++col) {
    for (int row = 0; row < 2; ++row) {
      const uint16_t v = static_cast<uint16_t>(c_order[row][col]);
      data.push_back(static_cast<uint8_t>(v >> 8));
      data.push_back(static_cast<uint8_t>(v));
    }
  }
  for (int major : {1, 2, 3}) {
    const Array a = ReadNpy(
        RawNpy(major,
               "{'descr': '>i2', 'fortran_order': True, 'shape': (2, 3), }",
               data),
        "f.npy");
    EXPECT_EQ(a.dtype, DType::kInt16);
    for (int i = 0; i < 6; ++i)
      EXPECT_EQ(a.GetAsDouble(i), c_order[i / 3][i % 3]) << i;
  }
  const cv::Mat m = ArrayToMat(
      ReadNpy(
          RawNpy(1,
                 "{\"descr\":\"<u2\",\"shape\":(1,2,),\"fortran_order\":False}",
                 Bytes{1, 0, 2, 1}),
          "q.npy"),
      "q.npy");
  EXPECT_EQ(m.type(), CV_32FC1);
  EXPECT_EQ(m.at<float>(0, 1), 258.0f);
}

TEST(Npy, Errors) {
  const Bytes good = EncodeNpy(Sequence(DType::kFloat32, {4, 5}));
  ExpectFileError([&] { ReadNpy(Bytes{}, "e.npy"); }, "e.npy", "empty file");
  for (size_t n : {size_t{3},
                   size_t{7},
                   size_t{9},
                   size_t{40},
                   size_t{127},
                   good.size() - 1}) {
    const Bytes b(good.begin(), good.begin() + n);
    ExpectFileError([&] { ReadNpy(b, "t.npy"); }, "t.npy", "truncated");
  }
  Bytes magic = good;
  magic[1] = 'M';
  ExpectFileError([&] { ReadNpy(magic, "m.npy"); }, "m.npy", "bad magic");
  Bytes version = good;
  version[6] = 9;
  ExpectFileError(
      [&] { ReadNpy(version, "v.npy"); }, "v.npy", "unsupported .npy version");
  const Bytes f4(80, 0);
  ExpectFileError(
      [&] {
        ReadNpy(
            RawNpy(1,
                   "{'descr': '<c8', 'fortran_order': False, 'shape': (10,), }",
                   f4),
            "c.npy");
      },
      "c.npy",
      "unsupported .npy dtype '<c8'");
  ExpectFileError(
      [&] {
        ReadNpy(RawNpy(1,
                       "{'descr': [('a', '<f4')], 'fortran_order': False, "
                       "'shape': (1,), }",
                       f4),
                "r.npy");
      },
      "r.npy",
      "bad .npy header");
  ExpectFileError(
      [&] {
        ReadNpy(RawNpy(1,
                       "{'descr': '<f4', 'fortran_order': False, 'shape': "
                       "(1000000000, 1000000000), }",
                       f4),
                "a.npy");
      },
      "a.npy",
      "1000000000x1000000000");
  ExpectFileError(
      [&] {
        ReadNpy(
            RawNpy(1,
                   "{'descr': '<f4', 'fortran_order': False, 'shape': (-3,), }",
                   f4),
            "n.npy");
      },
      "n.npy",
      "non-negative");
  ExpectFileError(
      [&] {
        ReadNpy(
            RawNpy(1,
                   "{'descr': '<f4', 'fortran_order': False, 'shape': (19,), }",
                   f4),
            "x.npy");
      },
      "x.npy",
      "trailing data");
  ExpectFileError([&] { ReadNpy(testing::TestDir() / "none.npy"); },
                  "none.npy",
                  "no such file");
  ExpectFileError(
      [&] { ArrayToMat(Sequence(DType::kFloat32, {5}), "one.npy"); },
      "one.npy",
      "expected (H, W)");
}

// Facts derived with python3 + numpy (np.load) on the same files.
TEST(Npy, RealTartanAirFlow) {
  PANCONVERT_REAL_SAMPLE(path, "tartanair/flow/000380_000381_flow.npy");
  const Bytes bytes = ReadFileBytes(path);
  const NpyHeader h = ReadNpyHeader(bytes, path);
  EXPECT_EQ(h.descr, "<f4");
  EXPECT_FALSE(h.fortran_order);
  EXPECT_EQ(h.data_offset, 128u);  // header length 118 + 10
  const Array a = ReadNpy(bytes, path);
  EXPECT_EQ(a.shape, (std::vector<int64_t>{480, 640, 2}));
  const cv::Mat flow = ArrayToMat(a, path);
  EXPECT_EQ(flow.type(), CV_32FC2);
  EXPECT_EQ(flow.at<cv::Vec2f>(0, 0),
            cv::Vec2f(-50.442325592041016f, -21.224933624267578f));
  EXPECT_EQ(flow.at<cv::Vec2f>(100, 200),
            cv::Vec2f(-8.823995590209961f, -5.456735610961914f));
  double lo, hi;
  cv::minMaxLoc(flow.reshape(1), &lo, &hi);
  EXPECT_FLOAT_EQ(static_cast<float>(lo), -95.70379f);
  EXPECT_FLOAT_EQ(static_cast<float>(hi), 105.03179f);
  EXPECT_EQ(EncodeNpy(a), bytes);  // our writer reproduces numpy's bytes
}

TEST(Npy, RealTartanAirDepth) {
  PANCONVERT_REAL_SAMPLE(path,
                         "tartanair_seq/depth_left/000000_left_depth.npy");
  const Array a = ReadNpy(path);
  EXPECT_EQ(a.shape, (std::vector<int64_t>{480, 640}));
  EXPECT_EQ(a.dtype, DType::kFloat32);
  const cv::Mat d = ArrayToMat(a, path);
  EXPECT_FLOAT_EQ(d.at<float>(0, 0), 0.16381836f);
  EXPECT_FLOAT_EQ(d.at<float>(240, 320), 0.37182617f);
  double lo, hi;
  cv::minMaxLoc(d, &lo, &hi);
  EXPECT_FLOAT_EQ(static_cast<float>(hi), 7.8203125f);
}

TEST(Npy, RealPickleNamedNpzIsRejected) {
  PANCONVERT_REAL_SAMPLE(path, "megadepth/scene_info/0015_0.1_0.3.npz");
  ExpectFileError([&] { ReadNpy(path); }, "0015_0.1_0.3.npz", "bad magic");
}

}  // namespace
}  // namespace panconvert
