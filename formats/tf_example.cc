#include "formats/tf_example.h"

#include "formats/file_error.h"

#include <algorithm>
#include <bit>
#include <cstring>
#include <utility>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

enum WireType : uint8_t {
  kVarint = 0,
  kFixed64 = 1,
  kLengthDelimited = 2,
  kFixed32 = 5,
};

// A bounds-checked cursor over one protobuf message.
class WireReader {
 public:
  WireReader(ByteSpan data, const fs::path& name, std::string what)
      : data_(data), name_(name), what_(std::move(what)) {}

  bool done() const { return offset_ == data_.size(); }

  uint64_t Varint() {
    uint64_t value = 0;
    for (int i = 0; i < 10; ++i) {
      if (offset_ == data_.size()) Fail("truncated varint");
      const uint8_t b = data_[offset_++];
      if (i == 9 && b > 1) Fail("varint longer than 64 bits");
      value |= uint64_t{b & 0x7fu} << (7 * i);
      if ((b & 0x80u) == 0) return value;
    }
    Fail("varint longer than 10 bytes");
  }

  // How many bytes have been consumed (the length of a varint read first).
  size_t VarintLengthRead() const { return offset_; }

  // The bytes of the next varint (checked), consumed.
  ByteSpan VarintBytes() {
    const size_t start = offset_;
    (void)Varint();
    return data_.subspan(start, offset_ - start);
  }

  // A field tag: its number and wire type (groups and unknown types
  // refused).
  std::pair<uint64_t, uint8_t> Tag() {
    const uint64_t tag = Varint();
    const uint64_t field = tag >> 3;
    const auto type = static_cast<uint8_t>(tag & 7u);
    if (field == 0) Fail("field number 0");
    if (type != kVarint && type != kFixed64 && type != kLengthDelimited &&
        type != kFixed32) {
      Fail("wire type " + std::to_string(type) +
           " (groups and unknown types are not used by tf.train.Example)");
    }
    return {field, type};
  }

  ByteSpan Take(uint64_t count, const char* what) {
    if (count > data_.size() - offset_) {
      Fail(std::string(what) + " of " + std::to_string(count) +
           " bytes runs past the " + std::to_string(data_.size() - offset_) +
           " bytes left");
    }
    const ByteSpan out = data_.subspan(offset_, count);
    offset_ += count;
    return out;
  }

  ByteSpan LengthDelimited() {
    return Take(Varint(), "length-delimited field");
  }

  // Skips the value of an unknown field.
  void Skip(uint8_t type) {
    if (type == kVarint) {
      (void)Varint();
    } else if (type == kFixed64) {
      (void)Take(8, "fixed64");
    } else if (type == kFixed32) {
      (void)Take(4, "fixed32");
    } else {
      (void)LengthDelimited();
    }
  }

  [[noreturn]] void Fail(const std::string& reason) const {
    throw FileError(name_,
                    "tf.train.Example: " + what_ + ": " + reason +
                        " (at byte " + std::to_string(offset_) + " of " +
                        std::to_string(data_.size()) + ")");
  }

 private:
  ByteSpan data_;
  const fs::path& name_;
  std::string what_;
  size_t offset_ = 0;
};

// The number of varints in a packed run; each must end inside it and be at
// most 10 bytes (checked again when decoded).
uint64_t CountVarints(ByteSpan run, const WireReader& in) {
  uint64_t count = 0;
  size_t length = 0;
  for (const uint8_t b : run) {
    ++length;
    if (length > 10) in.Fail("packed int64 list holds a varint over 10 bytes");
    if ((b & 0x80u) == 0) {
      ++count;
      length = 0;
    }
  }
  if (length != 0) in.Fail("packed int64 list ends inside a varint");
  return count;
}

void DecodeFloatValue(WireReader& in, uint8_t type, TfFeature& feature) {
  if (type == kFixed32) {
    feature.runs.push_back(in.Take(4, "float"));
    ++feature.count;
  } else if (type == kLengthDelimited) {
    const ByteSpan run = in.LengthDelimited();
    if (run.size() % 4 != 0) in.Fail("packed floats not a multiple of 4 bytes");
    feature.runs.push_back(run);
    feature.count += run.size() / 4;
  } else {
    in.Fail("float value of wire type " + std::to_string(type));
  }
}

void DecodeInt64Value(WireReader& in, uint8_t type, TfFeature& feature) {
  if (type == kVarint) {
    feature.runs.push_back(in.VarintBytes());
    ++feature.count;
  } else if (type == kLengthDelimited) {
    const ByteSpan run = in.LengthDelimited();
    feature.count += CountVarints(run, in);
    feature.runs.push_back(run);
  } else {
    in.Fail("int64 value of wire type " + std::to_string(type));
  }
}

// BytesList / FloatList / Int64List (field 1 = value) into `feature`.
void DecodeList(ByteSpan list,
                TfFeatureKind kind,
                TfFeature& feature,
                const fs::path& name,
                const std::string& key) {
  WireReader in(list, name, "feature \"" + key + "\"");
  while (!in.done()) {
    const auto [field, type] = in.Tag();
    if (field != 1) {
      in.Skip(type);
    } else if (kind == TfFeatureKind::kBytes) {
      if (type != kLengthDelimited) in.Fail("bytes value not length-delimited");
      feature.bytes.push_back(in.LengthDelimited());
      ++feature.count;
    } else if (kind == TfFeatureKind::kFloat) {
      DecodeFloatValue(in, type, feature);
    } else {
      DecodeInt64Value(in, type, feature);
    }
  }
}

// One Feature message: exactly one kind (a repeated field of the same kind
// merges, as protobuf does).
TfFeature DecodeFeature(ByteSpan message,
                        const fs::path& name,
                        const std::string& key) {
  TfFeature feature;
  WireReader in(message, name, "feature \"" + key + "\"");
  while (!in.done()) {
    const auto [field, type] = in.Tag();
    if (field < 1 || field > 3) {
      in.Skip(type);
      continue;
    }
    if (type != kLengthDelimited) in.Fail("list not length-delimited");
    const auto kind = static_cast<TfFeatureKind>(field);
    if (feature.kind != TfFeatureKind::kNone && feature.kind != kind) {
      in.Fail("holds more than one of bytes_list, float_list, int64_list");
    }
    feature.kind = kind;
    DecodeList(in.LengthDelimited(), kind, feature, name, key);
  }
  return feature;
}

// One map entry of Features: key = 1, value = 2.
void DecodeEntry(ByteSpan entry, const fs::path& name, TfExample& out) {
  WireReader in(entry, name, "feature map entry");
  std::string key;
  ByteSpan value;
  bool has_value = false;
  while (!in.done()) {
    const auto [field, type] = in.Tag();
    if ((field == 1 || field == 2) && type != kLengthDelimited) {
      in.Fail("key or value not length-delimited");
    }
    if (field == 1) {
      const ByteSpan k = in.LengthDelimited();
      key.assign(reinterpret_cast<const char*>(k.data()), k.size());
    } else if (field == 2) {
      value = in.LengthDelimited();
      has_value = true;
    } else {
      in.Skip(type);
    }
  }
  TfFeature feature = has_value ? DecodeFeature(value, name, key) : TfFeature();
  if (!out.emplace(key, std::move(feature)).second) {
    in.Fail("feature \"" + key + "\" appears twice");
  }
}

uint32_t LoadU32LE(const uint8_t* p) {
  uint32_t v = 0;
  std::memcpy(&v, p, 4);
  return v;
}

const TfFeature& CheckKind(const TfFeature& feature,
                           TfFeatureKind kind,
                           const fs::path& name,
                           const std::string& key) {
  if (feature.kind != kind && !(feature.kind == TfFeatureKind::kNone)) {
    static const char* const names[] = {
        "empty", "bytes_list", "float_list", "int64_list"};
    throw FileError(name,
                    "feature \"" + key + "\" is a " +
                        names[static_cast<int>(feature.kind)] + ", expected " +
                        names[static_cast<int>(kind)]);
  }
  return feature;
}

void AppendVarint(Bytes& out, uint64_t value) {
  while (value >= 0x80u) {
    out.push_back(static_cast<uint8_t>(value | 0x80u));
    value >>= 7;
  }
  out.push_back(static_cast<uint8_t>(value));
}

void AppendField(Bytes& out, uint64_t field, ByteSpan payload) {
  AppendVarint(out, (field << 3) | kLengthDelimited);
  AppendVarint(out, payload.size());
  out.insert(out.end(), payload.begin(), payload.end());
}

// One map entry {key, Feature{kind field -> list}}.
void AppendEntry(Bytes& features,
                 const std::string& key,
                 uint64_t kind_field,
                 const Bytes& list) {
  Bytes feature, entry;
  AppendField(feature, kind_field, list);
  AppendField(entry, 1, AsBytes(key));
  AppendField(entry, 2, feature);
  AppendField(features, 1, entry);
}

// A cursor over a message read piecewise through a TfReadFn: varints and
// short fields only, values skipped by position.
class SparseReader {
 public:
  SparseReader(const TfReadFn& read,
               uint64_t begin,
               uint64_t end,
               const fs::path& name,
               std::string what)
      : read_(read), pos_(begin), end_(end), name_(name), what_(what) {}

  bool done() const { return pos_ == end_; }
  uint64_t pos() const { return pos_; }

  uint64_t Varint() {
    uint8_t buffer[10];
    const size_t n = static_cast<size_t>(std::min<uint64_t>(10, end_ - pos_));
    read_(pos_, buffer, n);
    WireReader in(ByteSpan(buffer, n), name_, what_);
    const uint64_t value = in.Varint();
    pos_ += in.VarintLengthRead();
    return value;
  }

  std::pair<uint64_t, uint8_t> Tag() {
    const uint64_t tag = Varint();
    const auto type = static_cast<uint8_t>(tag & 7u);
    if ((tag >> 3) == 0) Fail("field number 0");
    if (type != kVarint && type != kFixed64 && type != kLengthDelimited &&
        type != kFixed32) {
      Fail("wire type " + std::to_string(type));
    }
    return {tag >> 3, type};
  }

  // The range of a length-delimited value, skipped.
  TfFeatureRange LengthDelimited() {
    const uint64_t length = Varint();
    if (length > end_ - pos_) {
      Fail("length-delimited field of " + std::to_string(length) +
           " bytes runs past the " + std::to_string(end_ - pos_) +
           " bytes left");
    }
    const TfFeatureRange range{pos_, length};
    pos_ += length;
    return range;
  }

  void Skip(uint8_t type) {
    if (type == kVarint) {
      (void)Varint();
    } else if (type == kLengthDelimited) {
      (void)LengthDelimited();
    } else {
      const uint64_t n = type == kFixed64 ? 8 : 4;
      if (n > end_ - pos_) Fail("truncated fixed-size field");
      pos_ += n;
    }
  }

  [[noreturn]] void Fail(const std::string& reason) const {
    throw FileError(name_,
                    "tf.train.Example: " + what_ + ": " + reason +
                        " (at byte " + std::to_string(pos_) + ")");
  }

 private:
  const TfReadFn& read_;
  uint64_t pos_;
  uint64_t end_;
  const fs::path& name_;
  std::string what_;
};

// Longest feature name the sparse index reads (TFDS names are short paths).
constexpr uint64_t kMaxFeatureName = 4096;

// One map entry: its key read, its value's range recorded.
void IndexEntry(const TfReadFn& read,
                const TfFeatureRange& entry,
                const fs::path& name,
                std::map<std::string, TfFeatureRange>& out) {
  SparseReader in(read,
                  entry.offset,
                  entry.offset + entry.length,
                  name,
                  "feature map entry");
  std::string key;
  TfFeatureRange value;
  while (!in.done()) {
    const auto [field, type] = in.Tag();
    if ((field == 1 || field == 2) && type != kLengthDelimited) {
      in.Fail("key or value not length-delimited");
    }
    if (field == 1) {
      const TfFeatureRange k = in.LengthDelimited();
      if (k.length > kMaxFeatureName) in.Fail("feature name over 4096 bytes");
      key.resize(k.length);
      read(k.offset, reinterpret_cast<uint8_t*>(key.data()), k.length);
    } else if (field == 2) {
      value = in.LengthDelimited();
    } else {
      in.Skip(type);
    }
  }
  if (!out.emplace(key, value).second) {
    in.Fail("feature \"" + key + "\" appears twice");
  }
}

}  // namespace

TfFeature DecodeTfFeature(ByteSpan message,
                          const fs::path& name,
                          const std::string& key) {
  return DecodeFeature(message, name, key);
}

std::map<std::string, TfFeatureRange> IndexTfExampleFeatures(
    uint64_t size, const TfReadFn& read, const fs::path& name) {
  std::map<std::string, TfFeatureRange> out;
  SparseReader example(read, 0, size, name, "Example");
  while (!example.done()) {
    const auto [field, type] = example.Tag();
    if (field != 1) {
      example.Skip(type);
      continue;
    }
    if (type != kLengthDelimited) example.Fail("features not length-delimited");
    const TfFeatureRange features = example.LengthDelimited();
    SparseReader in(read,
                    features.offset,
                    features.offset + features.length,
                    name,
                    "Features");
    while (!in.done()) {
      const auto [f, t] = in.Tag();
      if (f != 1) {
        in.Skip(t);
        continue;
      }
      if (t != kLengthDelimited) in.Fail("entry not length-delimited");
      IndexEntry(read, in.LengthDelimited(), name, out);
    }
  }
  return out;
}

TfExample DecodeTfExample(ByteSpan record, const fs::path& name) {
  TfExample out;
  WireReader in(record, name, "Example");
  while (!in.done()) {
    const auto [field, type] = in.Tag();
    if (field != 1) {
      in.Skip(type);
      continue;
    }
    if (type != kLengthDelimited) in.Fail("features not length-delimited");
    WireReader features(in.LengthDelimited(), name, "Features");
    while (!features.done()) {
      const auto [f, t] = features.Tag();
      if (f != 1) {
        features.Skip(t);
        continue;
      }
      if (t != kLengthDelimited) features.Fail("entry not length-delimited");
      DecodeEntry(features.LengthDelimited(), name, out);
    }
  }
  return out;
}

std::vector<float> FloatValues(const TfFeature& feature,
                               const fs::path& name,
                               const std::string& key) {
  CheckKind(feature, TfFeatureKind::kFloat, name, key);
  std::vector<float> values;
  values.reserve(feature.count);
  for (const ByteSpan run : feature.runs) {
    for (size_t i = 0; i + 4 <= run.size(); i += 4) {
      values.push_back(std::bit_cast<float>(LoadU32LE(run.data() + i)));
    }
  }
  return values;
}

std::vector<int64_t> Int64Values(const TfFeature& feature,
                                 uint64_t begin,
                                 uint64_t count,
                                 const fs::path& name,
                                 const std::string& key) {
  CheckKind(feature, TfFeatureKind::kInt64, name, key);
  if (begin > feature.count || count > feature.count - begin) {
    throw FileError(name,
                    "feature \"" + key + "\" holds " +
                        std::to_string(feature.count) + " values, not [" +
                        std::to_string(begin) + ", " +
                        std::to_string(begin + count) + ")");
  }
  std::vector<int64_t> values;
  values.reserve(count);
  uint64_t index = 0;
  for (const ByteSpan run : feature.runs) {
    WireReader in(run, name, "feature \"" + key + "\"");
    while (!in.done() && values.size() < count) {
      const uint64_t v = in.Varint();
      if (index++ >= begin) values.push_back(static_cast<int64_t>(v));
    }
    if (values.size() == count) break;
  }
  return values;
}

Bytes TfExampleWriter::Encode() const {
  Bytes features;
  for (const auto& [key, values] : bytes) {
    Bytes list;
    for (const Bytes& v : values) AppendField(list, 1, v);
    AppendEntry(features, key, 1, list);
  }
  for (const auto& [key, values] : floats) {
    Bytes packed;
    for (const float v : values)
      AppendU32LE(packed, std::bit_cast<uint32_t>(v));
    Bytes list;
    AppendField(list, 1, packed);
    AppendEntry(features, key, 2, list);
  }
  for (const auto& [key, values] : int64s) {
    Bytes packed;
    for (const int64_t v : values)
      AppendVarint(packed, static_cast<uint64_t>(v));
    Bytes list;
    AppendField(list, 1, packed);
    AppendEntry(features, key, 3, list);
  }
  Bytes example;
  AppendField(example, 1, features);
  return example;
}

}  // namespace panconvert
