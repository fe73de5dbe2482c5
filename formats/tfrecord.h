#pragma once

// TFRecord files (tensorflow/core/lib/io/record_writer.cc): a sequence of
// records, each
//   uint64 length (little-endian)
//   uint32 masked CRC-32C of the 8 length bytes
//   length bytes of data
//   uint32 masked CRC-32C of the data
// where mask(crc) = ((crc >> 15) | (crc << 17)) + 0xa282ead8. Files are not
// compressed (TFDS writes them plain).
//
// The reader is lazy: IndexTfRecords reads only the 12-byte headers (both
// CRCs of the length checked), seeking past the data, so a shard of large
// records (a 512x512 MOVi video is ~100 MB) is indexed without reading it;
// ReadTfRecord then reads one record and checks its data CRC. Errors are
// FileError naming the file and the record index.

#include "formats/binary_io.h"
#include "formats/tar.h"

#include <cstdint>
#include <filesystem>
#include <vector>

namespace panconvert {

// CRC-32C (Castagnoli, reflected polynomial 0x82f63b78), continuing `crc`
// (0 for a new checksum): Crc32c("123456789") = 0xe3069283.
// Uses SSE4.2's crc32 instruction where the CPU has it.
uint32_t Crc32c(ByteSpan bytes, uint32_t crc = 0);
// The byte-table computation on every host (tests compare the two).
uint32_t Crc32cPortable(ByteSpan bytes, uint32_t crc = 0);
// TFRecord's masked CRC-32C of `bytes`.
uint32_t MaskedCrc32c(ByteSpan bytes);

// One record of a file: its data's offset and length, and its index.
struct TfRecordEntry {
  uint64_t offset = 0;  // of the data (after the 12-byte header)
  uint64_t length = 0;
  uint64_t index = 0;
};

// The records of a file (headers only). Throws FileError naming the file
// and the record for a truncated header or data, a length CRC mismatch or a
// length beyond kMaxFileBytes. An empty file has no records.
std::vector<TfRecordEntry> IndexTfRecords(const RandomAccessFile& file);
std::vector<TfRecordEntry> IndexTfRecords(ByteSpan bytes,
                                          const std::filesystem::path& name);

// The data of one record, its CRC checked (FileError naming the record).
Bytes ReadTfRecord(const RandomAccessFile& file, const TfRecordEntry& entry);
// The same from a file held in memory (a view into `bytes`).
ByteSpan TfRecordData(ByteSpan bytes,
                      const std::filesystem::path& name,
                      const TfRecordEntry& entry);

// Appends one framed record holding `data` to `out`.
void AppendTfRecord(Bytes& out, ByteSpan data);

}  // namespace panconvert
