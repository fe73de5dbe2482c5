#include "formats/pyarrow_legacy.h"

#include "formats/pyarrow_legacy_writer.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

namespace panconvert {
namespace {

uint32_t U32At(const Bytes& bytes, size_t pos) {
  uint32_t value;
  std::memcpy(&value, bytes.data() + pos, 4);
  return value;
}

// ---------------------------------------------------------------------------
// The legacy pyarrow serialisation: byte layout of SerializedPyObject::WriteTo
// (serialize.cc) and the IPC framing (ipc/message.cc WriteMessage), asserted
// on our writer's bytes by offsets computed here, then parsed back.

TEST(PyarrowLegacy, NdarrayByteLayoutFollowsWriteTo) {
  std::vector<uint16_t> codes(4 * 5 * 6);
  for (size_t i = 0; i < codes.size(); ++i)
    codes[i] = static_cast<uint16_t>(i * 977);
  const ByteSpan data(reinterpret_cast<const uint8_t*>(codes.data()),
                      codes.size() * 2);
  const Bytes bytes =
      SerializeLegacyNdarray(LegacyDType::kUint16, {4, 5, 6}, data);
  // Header: num_tensors, num_sparse_tensors, num_ndarrays, num_buffers.
  EXPECT_EQ(U32At(bytes, 0), 0u);
  EXPECT_EQ(U32At(bytes, 4), 0u);
  EXPECT_EQ(U32At(bytes, 8), 1u);
  EXPECT_EQ(U32At(bytes, 12), 0u);
  // Schema message at 16 (already 8-aligned): continuation token, padded
  // metadata length (8 + length is a multiple of 8).
  size_t pos = 16;
  ASSERT_EQ(U32At(bytes, pos), 0xFFFFFFFFu);
  const uint32_t schema_length = U32At(bytes, pos + 4);
  EXPECT_EQ((8 + schema_length) % 8, 0u);
  pos += 8 + schema_length;  // schema messages have no body
  ASSERT_EQ(U32At(bytes, pos), 0xFFFFFFFFu);
  const uint32_t batch_length = U32At(bytes, pos + 4);
  EXPECT_EQ((8 + batch_length) % 8, 0u);
  // Record batch body: union type ids (1 byte -> 8), offsets (4 -> 8),
  // int32 validity (0), int32 value (4 -> 8) = 24 bytes.
  pos += 8 + batch_length + 24;
  // End of stream: 0xFFFFFFFF 0x00000000, then padding to 64.
  EXPECT_EQ(U32At(bytes, pos), 0xFFFFFFFFu);
  EXPECT_EQ(U32At(bytes, pos + 4), 0u);
  pos = (pos + 8 + 63) / 64 * 64;
  // Tensor message, metadata padded so that the body starts 64-aligned.
  ASSERT_EQ(U32At(bytes, pos), 0xFFFFFFFFu);
  const uint32_t tensor_length = U32At(bytes, pos + 4);
  EXPECT_EQ((8 + tensor_length) % 64, 0u);
  const size_t body = pos + 8 + tensor_length;
  EXPECT_EQ(body % 64, 0u);
  ASSERT_EQ(bytes.size(), (body + data.size() + 63) / 64 * 64);
  EXPECT_EQ(std::memcmp(bytes.data() + body, data.data(), data.size()), 0);

  const LegacyNdarray array = ParseLegacyNdarray(bytes);
  EXPECT_EQ(array.dtype, LegacyDType::kUint16);
  EXPECT_EQ(array.shape, (std::vector<int64_t>{4, 5, 6}));
  ASSERT_EQ(array.data.size(), data.size());
  EXPECT_EQ(array.data.data(), bytes.data() + body);
}

TEST(PyarrowLegacy, RoundTripsEveryDTypeAndLists) {
  for (LegacyDType dtype : {LegacyDType::kInt8,
                            LegacyDType::kUint8,
                            LegacyDType::kInt16,
                            LegacyDType::kUint16,
                            LegacyDType::kInt32,
                            LegacyDType::kUint32,
                            LegacyDType::kInt64,
                            LegacyDType::kUint64,
                            LegacyDType::kFloat16,
                            LegacyDType::kFloat32,
                            LegacyDType::kFloat64}) {
    Bytes data(static_cast<size_t>(3 * 2 * LegacyDTypeSize(dtype)));
    for (size_t i = 0; i < data.size(); ++i)
      data[i] = static_cast<uint8_t>(i * 31);
    // The parsed array is a view into the serialised bytes: keep them.
    const Bytes serialized = SerializeLegacyNdarray(dtype, {3, 2}, data);
    const LegacyNdarray array = ParseLegacyNdarray(serialized);
    EXPECT_EQ(array.dtype, dtype) << LegacyDTypeName(dtype);
    EXPECT_EQ(array.shape, (std::vector<int64_t>{3, 2}));
    EXPECT_TRUE(std::equal(
        data.begin(), data.end(), array.data.begin(), array.data.end()));
  }
  const std::vector<int64_t> ints = {0, 1, 2, -5, int64_t{1} << 40};
  EXPECT_EQ(ParseLegacyIntList(SerializeLegacyIntList(ints)), ints);
  EXPECT_TRUE(ParseLegacyIntList(SerializeLegacyIntList({})).empty());
  const std::vector<std::string> strings = {"imgs", "", "delta_bflows"};
  EXPECT_EQ(ParseLegacyStringList(SerializeLegacyStringList(strings)), strings);
  // A list is not an ndarray and vice versa.
  EXPECT_THROW(ParseLegacyNdarray(SerializeLegacyIntList(ints)),
               LegacyFormatError);
  EXPECT_THROW(ParseLegacyIntList(SerializeLegacyStringList(strings)),
               LegacyFormatError);
  EXPECT_THROW(ParseLegacyIntList(
                   SerializeLegacyNdarray(LegacyDType::kUint8, {1}, Bytes{7})),
               LegacyFormatError);
}

// Every truncation and every single-byte corruption of a value either parses
// to a consistent array or throws LegacyFormatError (never UB: run under
// ASan/UBSan in CI).
TEST(PyarrowLegacy, CorruptBytesThrowOrStayInBounds) {
  const Bytes data(2 * 3 * 4, 9);
  const Bytes good =
      SerializeLegacyNdarray(LegacyDType::kUint8, {2, 3, 4}, data);
  // The array's last byte; only the zero padding after it may be cut.
  const size_t data_end =
      static_cast<size_t>(ParseLegacyNdarray(good).data.data() - good.data()) +
      data.size();
  for (size_t n = 0; n < good.size(); ++n) {
    const Bytes cut(good.begin(), good.begin() + static_cast<long>(n));
    if (n < data_end) {
      EXPECT_THROW(ParseLegacyNdarray(cut), LegacyFormatError)
          << "length " << n;
    } else {
      EXPECT_EQ(ParseLegacyNdarray(cut).data.size(), data.size());
    }
  }
  std::mt19937 random(5);
  for (size_t pos = 0; pos < good.size(); ++pos) {
    for (int trial = 0; trial < 4; ++trial) {
      Bytes bad = good;
      bad[pos] = static_cast<uint8_t>(random());
      try {
        const LegacyNdarray array = ParseLegacyNdarray(bad);
        uint64_t elements = 1;
        for (int64_t s : array.shape) elements *= static_cast<uint64_t>(s);
        EXPECT_EQ(array.data.size(), elements * LegacyDTypeSize(array.dtype));
        EXPECT_GE(array.data.data(), bad.data());
        EXPECT_LE(array.data.data() + array.data.size(),
                  bad.data() + bad.size());
      } catch (const LegacyFormatError&) {
      }
    }
  }
  const Bytes list = SerializeLegacyStringList({"a", "bc"});
  for (size_t pos = 0; pos < list.size(); ++pos) {
    Bytes bad = list;
    bad[pos] ^= 0xA5;
    try {
      ParseLegacyStringList(bad);
    } catch (const LegacyFormatError&) {
    }
  }
}

// Found by panconvert_cvo_legacy_fuzzer: a list whose child declares a huge
// length made DecodeSequence reserve 128 GB before any element was checked.
// The input (kept in the fuzz corpus) must now fail cleanly.
TEST(PyarrowLegacy, ForgedChildLengthDoesNotDriveAllocation) {
  const char* source = std::getenv("PANCONVERT_SOURCE_DIR");
  if (source == nullptr) GTEST_SKIP() << "PANCONVERT_SOURCE_DIR is not set";
  const std::filesystem::path path =
      std::filesystem::path(source) /
      "formats/fuzz/corpus/cvo_legacy/regression-reserve-forged-length";
  std::ifstream in(path, std::ios::binary);
  ASSERT_TRUE(in) << path;
  const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                                   std::istreambuf_iterator<char>());
  EXPECT_THROW(ParseLegacyNdarray(bytes), LegacyFormatError);
}

}  // namespace
}  // namespace panconvert
