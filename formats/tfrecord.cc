#include "formats/tfrecord.h"

#include "formats/file_error.h"

#include <array>
#include <cstring>
#include <functional>
#include <string>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

constexpr size_t kHeaderBytes = 12;  // length + its masked CRC
constexpr size_t kFooterBytes = 4;   // masked CRC of the data
constexpr uint32_t kMaskDelta = 0xa282ead8u;

std::array<uint32_t, 256> MakeCrc32cTable() {
  std::array<uint32_t, 256> table{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t crc = i;
    for (int bit = 0; bit < 8; ++bit) {
      crc = (crc >> 1) ^ ((crc & 1u) ? 0x82f63b78u : 0u);
    }
    table[i] = crc;
  }
  return table;
}

uint32_t LoadU32LE(const uint8_t* p) {
  return uint32_t{p[0]} | (uint32_t{p[1]} << 8) | (uint32_t{p[2]} << 16) |
         (uint32_t{p[3]} << 24);
}

std::string RecordName(uint64_t index, uint64_t offset) {
  return "record " + std::to_string(index) + " (at byte " +
         std::to_string(offset) + ")";
}

using ReadFn = std::function<void(uint64_t offset, uint8_t* out, size_t n)>;

// Walks the headers of a file of `size` bytes.
std::vector<TfRecordEntry> IndexImpl(uint64_t size,
                                     const fs::path& name,
                                     const ReadFn& read) {
  std::vector<TfRecordEntry> entries;
  uint64_t offset = 0;
  while (offset < size) {
    const uint64_t index = entries.size();
    const std::string record = RecordName(index, offset);
    if (size - offset < kHeaderBytes) {
      throw FileError(name,
                      record + ": truncated header (" +
                          std::to_string(size - offset) + " of 12 bytes)");
    }
    uint8_t header[kHeaderBytes];
    read(offset, header, kHeaderBytes);
    uint64_t length = 0;
    for (int k = 7; k >= 0; --k) length = (length << 8) | header[k];
    if (MaskedCrc32c(ByteSpan(header, 8)) != LoadU32LE(header + 8)) {
      throw FileError(name,
                      record +
                          ": length CRC mismatch (not a TFRecord "
                          "file, or a corrupt header)");
    }
    const uint64_t left = size - offset - kHeaderBytes;
    if (length > kMaxFileBytes || left < kFooterBytes ||
        length > left - kFooterBytes) {
      throw FileError(name,
                      record + ": truncated: declares " +
                          std::to_string(length) + " data bytes but " +
                          std::to_string(left) + " bytes follow the header");
    }
    entries.push_back({offset + kHeaderBytes, length, index});
    offset += kHeaderBytes + length + kFooterBytes;
  }
  return entries;
}

void CheckDataCrc(ByteSpan data,
                  const uint8_t* stored,
                  const fs::path& name,
                  const TfRecordEntry& entry) {
  if (MaskedCrc32c(data) != LoadU32LE(stored)) {
    throw FileError(name,
                    RecordName(entry.index, entry.offset - kHeaderBytes) +
                        ": data CRC mismatch (corrupt record)");
  }
}

uint32_t Crc32cTable(ByteSpan bytes, uint32_t crc) {
  static const std::array<uint32_t, 256> table = MakeCrc32cTable();
  for (const uint8_t b : bytes) crc = table[(crc ^ b) & 0xffu] ^ (crc >> 8);
  return crc;
}

#if defined(__x86_64__)
// SSE4.2's crc32 instruction computes CRC-32C: 8 bytes per instruction
// instead of one table step per byte (a 100 MB MOVi record: ~0.6 s -> tens of
// ms on this machine).
__attribute__((target("sse4.2"))) uint32_t Crc32cSse42(ByteSpan bytes,
                                                       uint32_t crc) {
  const uint8_t* p = bytes.data();
  size_t n = bytes.size();
  uint64_t c = crc;
  for (; n >= 8; p += 8, n -= 8) {
    uint64_t word = 0;
    std::memcpy(&word, p, 8);
    c = __builtin_ia32_crc32di(c, word);
  }
  crc = static_cast<uint32_t>(c);
  for (; n > 0; ++p, --n) crc = __builtin_ia32_crc32qi(crc, *p);
  return crc;
}
#endif

}  // namespace

uint32_t Crc32c(ByteSpan bytes, uint32_t crc) {
#if defined(__x86_64__)
  static const bool sse42 = __builtin_cpu_supports("sse4.2");
  if (sse42) return ~Crc32cSse42(bytes, ~crc);
#endif
  return ~Crc32cTable(bytes, ~crc);
}

uint32_t Crc32cPortable(ByteSpan bytes, uint32_t crc) {
  return ~Crc32cTable(bytes, ~crc);
}

uint32_t MaskedCrc32c(ByteSpan bytes) {
  const uint32_t crc = Crc32c(bytes);
  return ((crc >> 15) | (crc << 17)) + kMaskDelta;
}

std::vector<TfRecordEntry> IndexTfRecords(const RandomAccessFile& file) {
  return IndexImpl(file.size(),
                   file.path(),
                   [&file](uint64_t offset, uint8_t* out, size_t n) {
                     file.ReadAt(offset, out, n);
                   });
}

std::vector<TfRecordEntry> IndexTfRecords(ByteSpan bytes,
                                          const fs::path& name) {
  return IndexImpl(
      bytes.size(), name, [bytes](uint64_t offset, uint8_t* out, size_t n) {
        std::copy_n(bytes.begin() + static_cast<ptrdiff_t>(offset), n, out);
      });
}

Bytes ReadTfRecord(const RandomAccessFile& file, const TfRecordEntry& entry) {
  Bytes data = file.ReadAt(entry.offset, entry.length + kFooterBytes);
  const ByteSpan payload(data.data(), entry.length);
  CheckDataCrc(payload, data.data() + entry.length, file.path(), entry);
  data.resize(entry.length);
  return data;
}

ByteSpan TfRecordData(ByteSpan bytes,
                      const fs::path& name,
                      const TfRecordEntry& entry) {
  if (entry.offset > bytes.size() ||
      entry.length + kFooterBytes > bytes.size() - entry.offset) {
    throw FileError(name,
                    RecordName(entry.index, entry.offset) + ": out of range");
  }
  const ByteSpan data = bytes.subspan(entry.offset, entry.length);
  CheckDataCrc(data, data.data() + entry.length, name, entry);
  return data;
}

void AppendTfRecord(Bytes& out, ByteSpan data) {
  const size_t start = out.size();
  AppendU64LE(out, data.size());
  AppendU32LE(out, MaskedCrc32c(ByteSpan(out.data() + start, 8)));
  out.insert(out.end(), data.begin(), data.end());
  AppendU32LE(out, MaskedCrc32c(data));
}

}  // namespace panconvert
