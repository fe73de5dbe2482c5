#include "formats/npy.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>

namespace panconvert {

namespace fs = std::filesystem;

namespace {

constexpr size_t kMaxRank = 8;

// Tokenizer for the small subset of Python literals .npy headers use.
class HeaderParser {
 public:
  HeaderParser(std::string_view text, const fs::path& name)
      : text_(text), name_(name) {}

  [[noreturn]] void Fail(const std::string& what) const {
    throw FileError(name_, "bad .npy header: " + what);
  }

  void SkipSpace() {
    while (pos_ < text_.size() &&
           (text_[pos_] == ' ' || text_[pos_] == '\t' || text_[pos_] == '\n' ||
            text_[pos_] == '\r')) {
      ++pos_;
    }
  }
  bool Consume(char c) {
    SkipSpace();
    if (pos_ < text_.size() && text_[pos_] == c) {
      ++pos_;
      return true;
    }
    return false;
  }
  void Expect(char c, const std::string& where) {
    if (!Consume(c)) Fail(std::string("expected '") + c + "' " + where);
  }
  std::string String() {
    SkipSpace();
    if (pos_ >= text_.size() || (text_[pos_] != '\'' && text_[pos_] != '"')) {
      Fail("expected a quoted string");
    }
    const char quote = text_[pos_++];
    const size_t end = text_.find(quote, pos_);
    if (end == std::string_view::npos) Fail("unterminated string");
    std::string s(text_.substr(pos_, end - pos_));
    pos_ = end + 1;
    return s;
  }
  bool Bool() {
    SkipSpace();
    if (text_.substr(pos_, 4) == "True") {
      pos_ += 4;
      return true;
    }
    if (text_.substr(pos_, 5) == "False") {
      pos_ += 5;
      return false;
    }
    Fail("fortran_order must be True or False");
  }
  int64_t Int() {
    SkipSpace();
    int64_t value = 0;
    int digits = 0;
    while (pos_ < text_.size() && text_[pos_] >= '0' && text_[pos_] <= '9') {
      value = value * 10 + (text_[pos_++] - '0');
      if (++digits > 15) Fail("shape dimension too large");
    }
    if (digits == 0) Fail("shape entries must be non-negative integers");
    if (pos_ < text_.size() && text_[pos_] == 'L') ++pos_;  // Python 2 long
    return value;
  }
  std::vector<int64_t> Shape() {
    Expect('(', "to open the shape tuple");
    std::vector<int64_t> shape;
    while (!Consume(')')) {
      if (shape.size() >= kMaxRank) Fail("more than 8 dimensions");
      shape.push_back(Int());
      if (!Consume(',')) {
        Expect(')', "after a shape entry");
        break;
      }
    }
    return shape;
  }

 private:
  std::string_view text_;
  const fs::path& name_;
  size_t pos_ = 0;
};

// The magic, the version into *h and the header text that follows them.
std::string_view ReadHeaderText(ByteReader& in, ByteSpan bytes, NpyHeader* h) {
  if (bytes.empty()) in.Fail("empty file, expected a .npy header");
  ByteSpan magic = in.Take(6, ".npy magic");
  static constexpr uint8_t kMagic[6] = {0x93, 'N', 'U', 'M', 'P', 'Y'};
  if (!std::equal(magic.begin(), magic.end(), kMagic)) {
    in.Fail("bad magic: expected \"\\x93NUMPY\"");
  }
  h->major_version = in.U8(".npy version");
  h->minor_version = in.U8(".npy version");
  uint64_t header_len = 0;
  if (h->major_version == 1 && h->minor_version == 0) {
    header_len = in.U16LE(".npy header length");
  } else if ((h->major_version == 2 || h->major_version == 3) &&
             h->minor_version == 0) {
    header_len = in.U32LE(".npy header length");
  } else {
    in.Fail("unsupported .npy version " + std::to_string(h->major_version) +
            "." + std::to_string(h->minor_version));
  }
  ByteSpan text_bytes = in.Take(header_len, ".npy header");
  return std::string_view(reinterpret_cast<const char*>(text_bytes.data()),
                          text_bytes.size());
}

// The header dict {'descr': ..., 'fortran_order': ..., 'shape': ...} into
// h's descr, fortran_order and shape; every key once, no others.
void ParseHeaderDict(std::string_view text,
                     const fs::path& name,
                     NpyHeader* h) {
  HeaderParser p(text, name);
  p.Expect('{', "at the start of the header dict");
  bool have_descr = false, have_order = false, have_shape = false;
  while (!p.Consume('}')) {
    const std::string key = p.String();
    p.Expect(':', "after key '" + key + "'");
    if (key == "descr") {
      h->descr = p.String();
      have_descr = true;
    } else if (key == "fortran_order") {
      h->fortran_order = p.Bool();
      have_order = true;
    } else if (key == "shape") {
      h->shape = p.Shape();
      have_shape = true;
    } else {
      p.Fail("unknown key '" + key + "'");
    }
    if (!p.Consume(',')) {
      p.Expect('}', "to close the header dict");
      break;
    }
  }
  if (!have_descr || !have_order || !have_shape) {
    p.Fail("missing descr, fortran_order or shape");
  }
}

// h->descr (byte-order char, kind char, item size) into h's dtype and
// big_endian; returns the item size.
size_t ParseDescr(const ByteReader& in, NpyHeader* h) {
  if (h->descr.size() < 3 || h->descr.size() > 4) {
    in.Fail("unsupported .npy dtype '" + h->descr + "'");
  }
  const char order = h->descr[0];
  const char kind = h->descr[1];
  const std::string size_text = h->descr.substr(2);
  if (!std::all_of(size_text.begin(), size_text.end(), [](char c) {
        return c >= '0' && c <= '9';
      })) {
    in.Fail("unsupported .npy dtype '" + h->descr + "'");
  }
  const size_t item = std::stoul(size_text);
  const std::optional<DType> dtype = DTypeFromKind(kind, item);
  if (!dtype ||
      (order != '<' && order != '>' && order != '|' && order != '=')) {
    in.Fail("unsupported .npy dtype '" + h->descr +
            "' (supported: b1, u1-u8, i1-i8, f2, f4, f8)");
  }
  if (order == '|' && item != 1) {
    in.Fail("bad .npy dtype '" + h->descr + "': '|' needs a 1-byte type");
  }
  h->dtype = *dtype;
  h->big_endian = order == '>';
  return item;
}

// The payload the header declares is exactly the rest of the file (with
// overflow-safe multiplication bounded by the file).
void CheckPayloadSize(const ByteReader& in, const NpyHeader& h, size_t item) {
  uint64_t count = 1;
  const uint64_t available = in.remaining();
  for (int64_t d : h.shape) {
    if (d != 0 && count > available / static_cast<uint64_t>(d)) {
      in.Fail("truncated: .npy header declares shape " +
              Array{h.shape, h.dtype, {}}.ShapeString() + " of " + h.descr +
              ", more than the " + std::to_string(available) +
              " data bytes in the file");
    }
    count *= static_cast<uint64_t>(d);
  }
  const uint64_t expected = count * item;
  if (expected != available) {
    in.Fail(std::string(available < expected ? "truncated" : "trailing data") +
            ": .npy header declares shape " +
            Array{h.shape, h.dtype, {}}.ShapeString() + " of " + h.descr +
            " (" + std::to_string(expected) + " bytes), file has " +
            std::to_string(available) + " data bytes");
  }
}

}  // namespace

NpyHeader ReadNpyHeader(ByteSpan bytes, const fs::path& name) {
  ByteReader in(bytes, name);
  NpyHeader h;
  const std::string_view text = ReadHeaderText(in, bytes, &h);
  ParseHeaderDict(text, name, &h);
  const size_t item = ParseDescr(in, &h);
  CheckPayloadSize(in, h, item);
  h.data_offset = in.offset();
  return h;
}

NpyHeader ReadNpyHeaderDict(ByteSpan bytes, const fs::path& name) {
  ByteReader in(bytes, name);
  NpyHeader h;
  const std::string_view text = ReadHeaderText(in, bytes, &h);
  ParseHeaderDict(text, name, &h);
  h.data_offset = in.offset();
  return h;
}

Array ReadNpy(ByteSpan bytes, const fs::path& name) {
  const NpyHeader h = ReadNpyHeader(bytes, name);
  Array a;
  a.shape = h.shape;
  a.dtype = h.dtype;
  a.data.assign(bytes.begin() + h.data_offset, bytes.end());
  const size_t item = DTypeSize(h.dtype);
  if (h.big_endian && item > 1) {
    for (size_t i = 0; i < a.data.size(); i += item) {
      std::reverse(a.data.begin() + i, a.data.begin() + i + item);
    }
  }
  if (h.fortran_order && a.shape.size() > 1) {
    a.data = FortranToC(a.data, a.shape, item);
  }
  return a;
}

Array ReadNpy(const fs::path& path) {
  const Bytes bytes = ReadFileBytes(path);
  return ReadNpy(bytes, path);
}

namespace {

// The v1.0 header of a C-order array with this descr and shape.
Bytes EncodeHeaderWithDescr(const std::string& descr,
                            const std::vector<int64_t>& shape) {
  std::string shape_text = "(";
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i) shape_text += ", ";
    shape_text += std::to_string(shape[i]);
  }
  if (shape.size() == 1) shape_text += ",";
  shape_text += ")";
  std::string header = "{'descr': '" + descr +
                       "', 'fortran_order': False, 'shape': " + shape_text +
                       ", }";
  const size_t unpadded = 10 + header.size() + 1;
  header.append((64 - unpadded % 64) % 64, ' ');
  header.push_back('\n');
  if (header.size() > 65535) {
    throw std::invalid_argument("EncodeNpy: header too long for version 1.0");
  }
  Bytes out = {0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0};
  AppendU16LE(out, static_cast<uint16_t>(header.size()));
  AppendString(out, header);
  return out;
}

}  // namespace

Bytes EncodeNpyHeader(DType dtype, const std::vector<int64_t>& shape) {
  const size_t item = DTypeSize(dtype);
  return EncodeHeaderWithDescr(std::string(item == 1 ? "|" : "<") +
                                   DTypeKind(dtype) + std::to_string(item),
                               shape);
}

Bytes EncodeNpyObjectHeader(const std::vector<int64_t>& shape) {
  return EncodeHeaderWithDescr("|O", shape);
}

Bytes EncodeNpy(const Array& array) {
  const size_t item = DTypeSize(array.dtype);
  if (array.data.size() != static_cast<size_t>(array.NumElements()) * item) {
    throw std::invalid_argument("EncodeNpy: data size does not match shape");
  }
  Bytes out = EncodeNpyHeader(array.dtype, array.shape);
  out.insert(out.end(), array.data.begin(), array.data.end());
  return out;
}

void WriteNpy(const fs::path& path, const Array& array) {
  WriteFileBytes(path, EncodeNpy(array));
}

}  // namespace panconvert
