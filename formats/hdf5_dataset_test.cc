#include "formats/hdf5_dataset.h"

#include "formats/half.h"
#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <cmath>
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
    a.data[i] = static_cast<uint8_t>(i * 5 + 3);
  if (dtype == DType::kFloat16 || dtype == DType::kFloat32 ||
      dtype == DType::kFloat64) {
    // Keep clear of NaN patterns so equality is meaningful.
    for (size_t i = DTypeSize(dtype) - 1; i < a.data.size();
         i += DTypeSize(dtype)) {
      a.data[i] = 0x3c;
    }
  }
  return a;
}

TEST(Hdf5Dataset, RoundTripStoredTypesBitExact) {
  const auto dir = testing::TestDir();
  for (DType dtype : {DType::kUInt8,
                      DType::kInt16,
                      DType::kUInt16,
                      DType::kInt32,
                      DType::kInt64,
                      DType::kFloat16,
                      DType::kFloat32,
                      DType::kFloat64}) {
    for (int gzip : {0, 9}) {
      const Array a = Sequence(dtype, {6, 10, 2});
      const auto path = dir / (std::to_string(gzip) + "_a.h5");
      WriteHdf5Dataset(path, "dataset", a, gzip);
      const Array back = ReadHdf5Dataset(path, "dataset");
      EXPECT_EQ(back.dtype, dtype) << DTypeName(dtype);
      EXPECT_EQ(back.shape, a.shape);
      EXPECT_EQ(back.data, a.data) << DTypeName(dtype) << " gzip " << gzip;
      // The in-memory overload reads the same bytes.
      const Bytes bytes = ReadFileBytes(path);
      EXPECT_EQ(ReadHdf5Dataset(bytes, path, "dataset").data, a.data);
    }
  }
}

TEST(Hdf5Dataset, TypedHelpersConvertInOurCode) {
  const auto dir = testing::TestDir();
  Array half;
  half.dtype = DType::kFloat16;
  half.shape = {2, 3};
  const uint16_t bits[6] = {0x3c00, 0x4000, 0x7e00, 18402, 0x0001, 0xc400};
  half.data.resize(12);
  std::memcpy(half.data.data(), bits, 12);
  WriteHdf5Dataset(dir / "depth.hdf5", "dataset", half, 9);
  const cv::Mat depth = ReadHypersimDepth(dir / "depth.hdf5");
  EXPECT_EQ(depth.type(), CV_32FC1);
  EXPECT_EQ(depth.at<float>(0, 0), 1.0f);
  EXPECT_TRUE(std::isnan(depth.at<float>(0, 2)));
  EXPECT_EQ(depth.at<float>(1, 0), 7.8828125f);
  EXPECT_EQ(depth.at<float>(1, 1), HalfToFloat(1));
  ExpectFileError([&] { ReadMegaDepthDepth(dir / "depth.hdf5"); },
                  "depth.hdf5",
                  "no dataset 'depth'");
  WriteHdf5Dataset(
      dir / "f32.hdf5", "dataset", Sequence(DType::kFloat32, {2, 3}));
  ExpectFileError([&] { ReadHypersimDepth(dir / "f32.hdf5"); },
                  "f32.hdf5",
                  "expected float16");
  WriteHdf5Dataset(
      dir / "flow.flo5", "flow", Sequence(DType::kFloat32, {4, 5, 2}), 5);
  EXPECT_EQ(ReadSpringFlow(dir / "flow.flo5").type(), CV_32FC2);
  ExpectFileError([&] { ReadSpringDisparity(dir / "flow.flo5"); },
                  "flow.flo5",
                  "no dataset 'disparity'");
  WriteHdf5Dataset(
      dir / "d.dsp5", "disparity", Sequence(DType::kFloat32, {4, 5, 2}));
  ExpectFileError([&] { ReadSpringDisparity(dir / "d.dsp5"); },
                  "d.dsp5",
                  "has shape 4x5x2, expected HxW");
  WriteHdf5Dataset(dir / "i.h5", "depth", Sequence(DType::kInt32, {4, 5}));
  ExpectFileError(
      [&] { ReadMegaDepthDepth(dir / "i.h5"); }, "i.h5", "floating-point");
  EXPECT_EQ(ListHdf5Datasets(dir / "flow.flo5"),
            std::vector<std::string>{"flow"});
}

TEST(Hdf5Dataset, CorruptInputs) {
  const auto dir = testing::TestDir();
  const auto path = dir / "g.h5";
  WriteHdf5Dataset(path, "dataset", Sequence(DType::kFloat32, {64, 64}), 6);
  const Bytes good = ReadFileBytes(path);
  ExpectFileError([&] { ReadHdf5Dataset(Bytes{}, "e.h5", "dataset"); },
                  "e.h5",
                  "empty file");
  Bytes magic = good;
  magic[1] = 'X';
  ExpectFileError(
      [&] { ReadHdf5Dataset(magic, "m.h5", "dataset"); }, "m.h5", "bad magic");
  for (size_t n : {size_t{8},
                   size_t{100},
                   size_t{700},
                   good.size() / 2,
                   good.size() - 1}) {
    const Bytes b(good.begin(), good.begin() + n);
    EXPECT_THROW(ReadHdf5Dataset(b, "t.h5", "dataset"), FileError) << n;
    WriteFileBytes(dir / "t.h5", b);
    EXPECT_THROW(ReadHdf5Dataset(dir / "t.h5", "dataset"), FileError) << n;
  }
  ExpectFileError([&] { ReadHdf5Dataset(dir / "none.h5", "dataset"); },
                  "none.h5",
                  "no such file");
  ExpectFileError([&] { ReadHdf5Dataset(dir, "dataset"); },
                  dir.filename().string(),
                  "is a directory");
  WriteFileBytes(dir / "text.h5", AsBytes("not hdf5 at all"));
  ExpectFileError([&] { ReadHdf5Dataset(dir / "text.h5", "dataset"); },
                  "text.h5",
                  "not an HDF5 file");
}

// Facts derived with python3 + h5py on the same file: dataset 'dataset',
// shape (768, 1024), dtype float16, gzip 9, chunks (96, 128), no NaN/Inf,
// v[0, 0] = 6.29296875, v[384, 512] = 7.8828125 (bits 18402), min 2.96,
// max 13.234.
TEST(Hdf5Dataset, RealHypersimDepth) {
  PANCONVERT_REAL_SAMPLE(
      path,
      "hypersim/ai_037_002/images/scene_cam_00_geometry_hdf5/"
      "frame.0000.depth_meters.hdf5");
  const Array raw = ReadHdf5Dataset(path, "dataset");
  EXPECT_EQ(raw.dtype, DType::kFloat16);
  EXPECT_EQ(raw.shape, (std::vector<int64_t>{768, 1024}));
  uint16_t bits;
  std::memcpy(&bits, raw.data.data() + 2 * (384 * 1024 + 512), 2);
  EXPECT_EQ(bits, 18402);
  const cv::Mat depth = ReadHypersimDepth(path);
  EXPECT_EQ(depth.at<float>(0, 0), 6.29296875f);
  EXPECT_EQ(depth.at<float>(384, 512), 7.8828125f);
  double lo, hi;
  cv::minMaxLoc(depth, &lo, &hi);
  EXPECT_EQ(static_cast<float>(lo), HalfToFloat(FloatToHalf(2.96f)));
  EXPECT_EQ(static_cast<float>(hi), HalfToFloat(FloatToHalf(13.234f)));
  EXPECT_EQ(cv::countNonZero(depth != depth), 0);  // no NaN in this frame
}

TEST(Hdf5Dataset, RealHypersimCameraTrajectory) {
  PANCONVERT_REAL_SAMPLE(
      path,
      "hypersim/ai_037_002/_detail/cam_00/camera_keyframe_positions.hdf5");
  const Array positions = ReadHdf5Dataset(path, "dataset");
  EXPECT_EQ(positions.dtype, DType::kFloat64);
  EXPECT_EQ(positions.shape, (std::vector<int64_t>{100, 3}));
  EXPECT_DOUBLE_EQ(positions.GetAsDouble(0), 2.91323471069336);
  EXPECT_DOUBLE_EQ(positions.GetAsDouble(1), -443.65399169921886);
  const Array orientations = ReadHdf5Dataset(
      path.parent_path() / "camera_keyframe_orientations.hdf5", "dataset");
  EXPECT_EQ(orientations.shape, (std::vector<int64_t>{100, 3, 3}));
  EXPECT_DOUBLE_EQ(orientations.GetAsDouble(5), -0.999956488609314);
}

}  // namespace
}  // namespace panconvert
