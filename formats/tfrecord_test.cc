#include "formats/tfrecord.h"

#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace panconvert {
namespace {

using testing::ExpectFileError;

Bytes ToBytes(const std::string& s) { return Bytes(s.begin(), s.end()); }

// RFC 3720 (iSCSI) appendix B.4 test vectors and the common check value.
TEST(Crc32c, KnownVectors) {
  EXPECT_EQ(Crc32c(AsBytes("123456789")), 0xe3069283u);
  EXPECT_EQ(Crc32c(Bytes(32, 0x00)), 0x8a9136aau);
  EXPECT_EQ(Crc32c(Bytes(32, 0xff)), 0x62a8ab43u);
  Bytes ascending(32), descending(32);
  for (int i = 0; i < 32; ++i) {
    ascending[i] = static_cast<uint8_t>(i);
    descending[i] = static_cast<uint8_t>(31 - i);
  }
  EXPECT_EQ(Crc32c(ascending), 0x46dd794eu);
  EXPECT_EQ(Crc32c(descending), 0x113fdb5cu);
  EXPECT_EQ(Crc32c(Bytes()), 0u);
  // Continuing a checksum equals one pass over the concatenation.
  EXPECT_EQ(Crc32c(AsBytes("6789"), Crc32c(AsBytes("12345"))), 0xe3069283u);
}

// The hardware path (where taken) equals the table path at every length and
// alignment.
TEST(Crc32c, HardwareEqualsPortable) {
  Bytes data(1000);
  for (size_t i = 0; i < data.size(); ++i) {
    data[i] = static_cast<uint8_t>(i * 131 + 7);
  }
  for (size_t start = 0; start < 9; ++start) {
    for (size_t n = 0; n + start < 300; n += 7) {
      const ByteSpan piece(data.data() + start, n);
      EXPECT_EQ(Crc32c(piece, 0x1234u), Crc32cPortable(piece, 0x1234u));
    }
  }
  EXPECT_EQ(Crc32cPortable(AsBytes("123456789")), 0xe3069283u);
}

TEST(Crc32c, MaskIsTensorFlows) {
  // mask(c) = rotate-right-15(c) + 0xa282ead8 (tensorflow crc32c.h Mask).
  const uint32_t crc = Crc32c(AsBytes("123456789"));
  EXPECT_EQ(MaskedCrc32c(AsBytes("123456789")),
            ((crc >> 15) | (crc << 17)) + 0xa282ead8u);
}

Bytes ThreeRecords() {
  Bytes file;
  AppendTfRecord(file, ToBytes("first"));
  AppendTfRecord(file, Bytes());
  AppendTfRecord(file, ToBytes(std::string(1000, 'x')));
  return file;
}

TEST(TfRecord, IndexAndReadRoundTrip) {
  const Bytes file = ThreeRecords();
  // 12-byte header + data + 4-byte footer each.
  EXPECT_EQ(file.size(), 3u * 16u + 5u + 0u + 1000u);
  const std::vector<TfRecordEntry> entries = IndexTfRecords(file, "a.tfrecord");
  ASSERT_EQ(entries.size(), 3u);
  EXPECT_EQ(entries[0].offset, 12u);
  EXPECT_EQ(entries[0].length, 5u);
  EXPECT_EQ(entries[1].length, 0u);
  EXPECT_EQ(entries[2].index, 2u);
  const ByteSpan first = TfRecordData(file, "a.tfrecord", entries[0]);
  EXPECT_EQ(std::string(first.begin(), first.end()), "first");
  // The length header is little-endian with the masked CRC of its 8 bytes.
  EXPECT_EQ(file[0], 5);
  EXPECT_EQ(MaskedCrc32c(ByteSpan(file.data(), 8)),
            uint32_t{file[8]} | uint32_t{file[9]} << 8 |
                uint32_t{file[10]} << 16 | uint32_t{file[11]} << 24);
}

TEST(TfRecord, ReadsFromFileLazily) {
  const auto dir = testing::TestDir();
  const auto path = dir / "movi-train.tfrecord-00000-of-00001";
  WriteFileBytes(path, ThreeRecords());
  RandomAccessFile file(path);
  const std::vector<TfRecordEntry> entries = IndexTfRecords(file);
  ASSERT_EQ(entries.size(), 3u);
  EXPECT_EQ(ReadTfRecord(file, entries[2]), ToBytes(std::string(1000, 'x')));
  EXPECT_TRUE(IndexTfRecords(Bytes(), "empty").empty());
}

TEST(TfRecord, CorruptionNamesFileAndRecord) {
  const Bytes good = ThreeRecords();
  const std::vector<TfRecordEntry> entries = IndexTfRecords(good, "s");
  // A flipped data byte of record 2: its CRC fails when read.
  Bytes data_flip = good;
  data_flip[entries[2].offset + 10] ^= 1;
  const auto flipped = IndexTfRecords(data_flip, "shard-x");
  ExpectFileError([&] { TfRecordData(data_flip, "shard-x", flipped[2]); },
                  "shard-x",
                  "record 2 (at byte 37): data CRC mismatch");
  // A flipped length byte: the length CRC fails at indexing.
  Bytes length_flip = good;
  length_flip[entries[1].offset - 12] ^= 4;
  ExpectFileError([&] { IndexTfRecords(length_flip, "shard-y"); },
                  "shard-y",
                  "record 1 (at byte 21): length CRC mismatch");
  // Truncated data and truncated header.
  Bytes cut(good.begin(), good.end() - 5);
  ExpectFileError([&] { IndexTfRecords(cut, "shard-z"); },
                  "shard-z",
                  "record 2 (at byte 37): truncated: declares 1000");
  Bytes header_cut(good.begin(), good.begin() + 21 + 7);
  ExpectFileError([&] { IndexTfRecords(header_cut, "shard-w"); },
                  "shard-w",
                  "record 1 (at byte 21): truncated header (7 of 12 bytes)");
  // A huge length with a valid CRC is refused before any allocation.
  Bytes huge;
  AppendU64LE(huge, uint64_t{1} << 62);
  AppendU32LE(huge, MaskedCrc32c(huge));
  AppendU32LE(huge, 0);
  ExpectFileError([&] { IndexTfRecords(huge, "shard-h"); },
                  "shard-h",
                  "truncated: declares 4611686018427387904");
}

}  // namespace
}  // namespace panconvert
