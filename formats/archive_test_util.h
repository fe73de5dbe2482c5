#pragma once

// Hand-built zip and tar archives for tests: every field settable, so that
// the damaged archives the index must refuse (lying sizes, wrong CRCs,
// duplicate names, links, hostile paths) can be written byte by byte.

#include "formats/binary_io.h"
#include "formats/tar.h"

#include <cstring>
#include <string>
#include <vector>

namespace panconvert::test {

inline uint32_t Crc32(ByteSpan data) {
  uint32_t crc = 0xffffffffu;
  for (const uint8_t byte : data) {
    crc ^= byte;
    for (int k = 0; k < 8; ++k)
      crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1u)));
  }
  return ~crc;
}

// One member of a stored (uncompressed) zip.
struct RawZipMember {
  std::string name;
  Bytes data;
  // Overrides of what the headers declare (0 = the true value).
  uint64_t declared_size = 0;
  uint32_t crc = 0;
  uint32_t unix_mode = 0100644;  // S_IFLNK | 0777 = 0120777 for a link
  uint16_t method = 0;           // 0 stored, 8 deflate (data as given)
};

inline void PutU16(Bytes& out, uint32_t v) {
  AppendU16LE(out, static_cast<uint16_t>(v));
}

// A zip whose members are written as given: local header, data, then the
// central directory and its end record.
inline Bytes MakeRawZip(const std::vector<RawZipMember>& members) {
  Bytes out, central;
  for (const RawZipMember& m : members) {
    const uint32_t offset = static_cast<uint32_t>(out.size());
    const uint32_t crc = m.crc != 0 ? m.crc : Crc32(m.data);
    const uint32_t size = static_cast<uint32_t>(
        m.declared_size != 0 ? m.declared_size : m.data.size());
    const uint32_t compressed = static_cast<uint32_t>(m.data.size());
    for (Bytes* header : {&out, &central}) {
      const bool local = header == &out;
      AppendU32LE(*header, local ? 0x04034b50u : 0x02014b50u);
      if (!local) PutU16(*header, (3u << 8) | 20u);  // made by: Unix
      PutU16(*header, 20);                           // version needed
      PutU16(*header, 0);                            // flags
      PutU16(*header, m.method);
      PutU16(*header, 0);     // time
      PutU16(*header, 0x21);  // date 1980-01-01
      AppendU32LE(*header, crc);
      AppendU32LE(*header, compressed);
      AppendU32LE(*header, size);
      PutU16(*header, static_cast<uint32_t>(m.name.size()));
      PutU16(*header, 0);  // extra
      if (!local) {
        PutU16(*header, 0);  // comment
        PutU16(*header, 0);  // disk
        PutU16(*header, 0);  // internal attributes
        AppendU32LE(*header, m.unix_mode << 16);
        AppendU32LE(*header, offset);
      }
      header->insert(header->end(), m.name.begin(), m.name.end());
    }
    out.insert(out.end(), m.data.begin(), m.data.end());
  }
  const uint32_t central_offset = static_cast<uint32_t>(out.size());
  out.insert(out.end(), central.begin(), central.end());
  AppendU32LE(out, 0x06054b50u);
  PutU16(out, 0);
  PutU16(out, 0);
  PutU16(out, static_cast<uint32_t>(members.size()));
  PutU16(out, static_cast<uint32_t>(members.size()));
  AppendU32LE(out, static_cast<uint32_t>(central.size()));
  AppendU32LE(out, central_offset);
  PutU16(out, 0);
  return out;
}

// A tar header block of any type (GNU magic), checksum filled in.
inline Bytes RawTarHeader(const std::string& name,
                          char type,
                          uint64_t size,
                          const std::string& link = {}) {
  auto header = MakeTarHeader("x", size);
  std::memset(header.data(), 0, 100);
  std::memcpy(header.data(), name.data(), std::min<size_t>(name.size(), 100));
  header[156] = static_cast<uint8_t>(type);
  std::memcpy(
      header.data() + 157, link.data(), std::min<size_t>(link.size(), 100));
  std::memset(header.data() + 148, ' ', 8);
  uint32_t sum = 0;
  for (const uint8_t b : header) sum += b;
  char text[8];
  std::snprintf(text, sizeof(text), "%06o", sum);
  std::memcpy(header.data() + 148, text, 7);
  header[155] = ' ';
  return Bytes(header.begin(), header.end());
}

// Appends `data` padded to 512 bytes.
inline void AppendTarData(Bytes& out, ByteSpan data) {
  out.insert(out.end(), data.begin(), data.end());
  out.resize((out.size() + 511) / 512 * 512, 0);
}

inline void AppendTarEnd(Bytes& out) { out.resize(out.size() + 1024, 0); }

}  // namespace panconvert::test
