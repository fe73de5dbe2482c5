#include "formats/hdf5_dataset.h"

#include "formats/half.h"
#include "formats/hdf5_dataset_internal.h"
#include "formats/test_util.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <thread>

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

// Reads through H5Dread alone (no direct chunk reads), to compare with.
Array ReadThroughLibrary(const std::filesystem::path& path,
                         const std::string& dataset) {
  return internal::ReadHdf5Dataset(
      path, dataset, internal::Hdf5Reads::kLibraryOnly);
}

// Writes `a` (uint16, rank 2) with the HDF5 API itself: chunk shape, filters
// and byte order that WriteHdf5Dataset does not offer. rows_written < rows
// leaves the chunks below unallocated (fill value 0).
void WriteUint16WithApi(const std::filesystem::path& path,
                        const Array& a,
                        const std::vector<hsize_t>& chunk,
                        bool shuffle,
                        bool big_endian,
                        hsize_t rows_written) {
  const hsize_t dims[2] = {static_cast<hsize_t>(a.shape[0]),
                           static_cast<hsize_t>(a.shape[1])};
  const hid_t file =
      H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  const hid_t space = H5Screate_simple(2, dims, nullptr);
  const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
  H5Pset_chunk(dcpl, 2, chunk.data());
  if (shuffle) H5Pset_shuffle(dcpl);
  H5Pset_deflate(dcpl, 6);
  const hid_t dset = H5Dcreate2(file,
                                "dataset",
                                big_endian ? H5T_STD_U16BE : H5T_STD_U16LE,
                                space,
                                H5P_DEFAULT,
                                dcpl,
                                H5P_DEFAULT);
  const hsize_t start[2] = {0, 0};
  const hsize_t count[2] = {rows_written, dims[1]};
  const hid_t file_part = H5Dget_space(dset);
  H5Sselect_hyperslab(
      file_part, H5S_SELECT_SET, start, nullptr, count, nullptr);
  const hid_t mem = H5Screate_simple(2, count, nullptr);
  ASSERT_GE(
      H5Dwrite(dset, H5T_STD_U16LE, mem, file_part, H5P_DEFAULT, a.data.data()),
      0);
  H5Sclose(mem);
  H5Sclose(file_part);
  H5Dclose(dset);
  H5Pclose(dcpl);
  H5Sclose(space);
  H5Fclose(file);
}

// Multi-chunk datasets whose edges cut chunks: the direct chunk reads give
// the written bytes and the same bytes as H5Dread, from a file and from
// memory, in every rank and element size.
TEST(Hdf5Dataset, DirectChunkReadsMatchTheLibrary) {
  const auto dir = testing::TestDir();
  for (const auto& [dtype, shape] :
       std::vector<std::pair<DType, std::vector<int64_t>>>{
           {DType::kUInt16, {300, 520}},
           {DType::kFloat32, {257, 3}},
           {DType::kFloat16, {70, 300, 3}},
           {DType::kUInt8, {1000}},
           {DType::kFloat64, {2, 513, 2, 2}}}) {
    const Array a = Sequence(dtype, shape);
    const auto path = dir / ("multi_" + a.ShapeString() + ".h5");
    WriteHdf5Dataset(path, "dataset", a, 4);  // chunks of at most 256
    const Array direct = ReadHdf5Dataset(path, "dataset");
    EXPECT_EQ(direct.shape, a.shape);
    EXPECT_EQ(direct.data, a.data) << a.ShapeString();
    EXPECT_EQ(ReadThroughLibrary(path, "dataset").data, a.data);
    EXPECT_EQ(ReadHdf5Dataset(ReadFileBytes(path), path, "dataset").data,
              a.data);
  }
}

// Layouts the direct reads leave to H5Dread: shuffle before deflate, a
// big-endian stored type, unallocated chunks (fill value 0).
TEST(Hdf5Dataset, OtherChunkLayoutsGoThroughTheLibrary) {
  const auto dir = testing::TestDir();
  const Array a = Sequence(DType::kUInt16, {100, 90});
  WriteUint16WithApi(dir / "shuffle.h5", a, {32, 40}, true, false, 100);
  EXPECT_EQ(ReadHdf5Dataset(dir / "shuffle.h5", "dataset").data, a.data);
  WriteUint16WithApi(dir / "be.h5", a, {32, 40}, false, true, 100);
  EXPECT_EQ(ReadHdf5Dataset(dir / "be.h5", "dataset").data, a.data);
  WriteUint16WithApi(dir / "part.h5", a, {32, 40}, false, false, 40);
  Array expected = a;
  std::fill(expected.data.begin() + 40 * 90 * 2, expected.data.end(), 0);
  EXPECT_EQ(ReadHdf5Dataset(dir / "part.h5", "dataset").data, expected.data);
}

// A damaged deflate stream inside one chunk is an error naming the file and
// the chunk (the zlib stream's Adler-32 catches what decodes to the right
// size).
TEST(Hdf5Dataset, CorruptChunkNamesTheChunk) {
  const auto dir = testing::TestDir();
  const Array a = Sequence(DType::kUInt16, {300, 300});
  const auto path = dir / "chunks.h5";
  WriteHdf5Dataset(path, "dataset", a, 1);
  // The stored bytes of chunk (256, 0), as the library returns them.
  Bytes stored;
  {
    const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    const hid_t dset = H5Dopen2(file, "dataset", H5P_DEFAULT);
    const hsize_t offset[2] = {256, 0};
    hsize_t size = 0;
    ASSERT_GE(H5Dget_chunk_storage_size(dset, offset, &size), 0);
    stored.resize(size);
    uint32_t mask = 0;
    ASSERT_GE(H5Dread_chunk(dset, H5P_DEFAULT, offset, &mask, stored.data()),
              0);
    H5Dclose(dset);
    H5Fclose(file);
  }
  Bytes file = ReadFileBytes(path);
  const auto at =
      std::search(file.begin(), file.end(), stored.begin(), stored.end());
  ASSERT_NE(at, file.end());
  at[static_cast<std::ptrdiff_t>(stored.size() / 2)] ^= 0x5a;
  WriteFileBytes(dir / "bad.h5", file);
  ExpectFileError([&] { ReadHdf5Dataset(dir / "bad.h5", "dataset"); },
                  "bad.h5",
                  "chunk at (256, 0) does not inflate");
  ExpectFileError([&] { ReadHdf5Dataset(file, "mem.h5", "dataset"); },
                  "mem.h5",
                  "chunk at (256, 0)");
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

// A compact dataset (data inside the object header) whose dataspace is
// patched to declare more elements than the header holds: an error, never a
// copy past the header's buffer.
TEST(Hdf5Dataset, CompactDataShorterThanItsShape) {
  const auto dir = testing::TestDir();
  const auto path = dir / "compact.h5";
  const hsize_t dims[2] = {2, 4};
  const uint8_t values[8] = {1, 2, 3, 4, 5, 6, 7, 8};
  const hid_t file =
      H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  const hid_t space = H5Screate_simple(2, dims, nullptr);
  const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
  H5Pset_layout(dcpl, H5D_COMPACT);
  const hid_t dset = H5Dcreate2(
      file, "dataset", H5T_STD_U8LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  ASSERT_GE(
      H5Dwrite(dset, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, values),
      0);
  H5Dclose(dset);
  H5Pclose(dcpl);
  H5Sclose(space);
  H5Fclose(file);
  EXPECT_EQ(ReadHdf5Dataset(path, "dataset").data, Bytes(values, values + 8));

  // Current and maximum dimensions are 64-bit lengths: 2, 4 -> 30, 60.
  Bytes bytes = ReadFileBytes(path);
  const uint8_t old_dims[16] = {2, 0, 0, 0, 0, 0, 0, 0, 4, 0, 0, 0, 0, 0, 0, 0};
  int patched = 0;
  for (auto it = bytes.begin();
       (it = std::search(it, bytes.end(), old_dims, old_dims + 16)) !=
       bytes.end();
       ++patched) {
    it[0] = 30;
    it[8] = 60;
  }
  ASSERT_GE(patched, 1);
  ExpectFileError([&] { ReadHdf5Dataset(bytes, "c.h5", "dataset"); },
                  "c.h5",
                  "more than its 8 stored bytes");
  WriteFileBytes(path, bytes);
  ExpectFileError([&] { ReadHdf5Dataset(path, "dataset"); },
                  "compact.h5",
                  "more than its 8 stored bytes");
}

// libhdf5 is thread-safe here, so its error printing is per thread: a
// truncated file read from a fresh thread prints no HDF5-DIAG stack, and the
// FileError carries HDF5's innermost message instead.
TEST(Hdf5Dataset, TruncatedFilePrintsNothingAndNamesHdf5sReason) {
  const auto dir = testing::TestDir();
  const auto path = dir / "t.h5";
  WriteHdf5Dataset(path, "dataset", Sequence(DType::kFloat32, {64, 64}), 6);
  Bytes bytes = ReadFileBytes(path);
  bytes.resize(bytes.size() / 2);
  WriteFileBytes(path, bytes);
  std::string message;
  ::testing::internal::CaptureStderr();
  std::thread reader([&] {
    try {
      ReadHdf5Dataset(path, "dataset");
    } catch (const FileError& e) {
      message = e.what();
    }
  });
  reader.join();
  const std::string printed = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(printed.find("HDF5-DIAG"), std::string::npos) << printed;
  EXPECT_NE(message.find("t.h5"), std::string::npos) << message;
  EXPECT_NE(message.find("(HDF5: truncated file: eof = "), std::string::npos)
      << message;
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
  // Its 64 deflated chunks, read directly, give H5Dread's bytes.
  EXPECT_EQ(raw.data, ReadThroughLibrary(path, "dataset").data);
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
