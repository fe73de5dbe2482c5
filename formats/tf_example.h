#pragma once

// A strict decoder (and a small encoder) of tf.train.Example, the protobuf
// message TFRecord files of TensorFlow Datasets hold
// (tensorflow/core/example/example.proto, feature.proto):
//   Example  { Features features = 1; }
//   Features { map<string, Feature> feature = 1; }
//   Feature  { oneof kind { BytesList bytes_list = 1; FloatList float_list = 2;
//                           Int64List int64_list = 3; } }
//   BytesList { repeated bytes value = 1; }
//   FloatList { repeated float value = 1 [packed = true]; }
//   Int64List { repeated int64 value = 1 [packed = true]; }
// Packed and unpacked repeated numbers are both accepted, as protobuf
// parsers do. There is no message-size limit (a MOVi video record is ~100 MB),
// but every length is checked against the bytes left in its message, varints
// are at most 10 bytes, groups and unknown wire types are refused, and a
// duplicate feature name or a Feature with two kinds is a FileError.
// Unknown fields of known wire types are skipped (protobuf's rule).
//
// Decoding keeps views into the record: nothing is copied, and the numbers
// of a large int64 list are decoded only when asked for (Int64Values).

#include "formats/binary_io.h"

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace panconvert {

enum class TfFeatureKind { kNone, kBytes, kFloat, kInt64 };

struct TfFeature {
  TfFeatureKind kind = TfFeatureKind::kNone;
  std::vector<ByteSpan> bytes;  // kBytes: each value
  // kFloat / kInt64: the runs that hold the values (a packed payload, or the
  // encoding of one unpacked value), in order; `count` values in all.
  std::vector<ByteSpan> runs;
  uint64_t count = 0;
};

using TfExample = std::map<std::string, TfFeature>;

// Decodes one serialized Example. `name` names the record in errors (e.g.
// "movi_f-train.tfrecord-00000-of-00001 record 3").
TfExample DecodeTfExample(ByteSpan record, const std::filesystem::path& name);

// One Feature message (the value of a map entry) on its own.
TfFeature DecodeTfFeature(ByteSpan message,
                          const std::filesystem::path& name,
                          const std::string& key);

// Where each feature's Feature message lies in a record of `size` bytes,
// found by reading only the message headers and names through `read`
// (offset, out, count): the values are skipped, so a 100 MB record is
// indexed with a few hundred small reads. The same checks as
// DecodeTfExample on everything it reads.
struct TfFeatureRange {
  uint64_t offset = 0;  // within the record
  uint64_t length = 0;
};
using TfReadFn = std::function<void(uint64_t offset, uint8_t* out, size_t n)>;
std::map<std::string, TfFeatureRange> IndexTfExampleFeatures(
    uint64_t size, const TfReadFn& read, const std::filesystem::path& name);

// The values of a float / int64 feature (FileError naming `name` and the
// feature when the kind differs). Int64Values decodes values
// [begin, begin + count) only.
std::vector<float> FloatValues(const TfFeature& feature,
                               const std::filesystem::path& name,
                               const std::string& key);
std::vector<int64_t> Int64Values(const TfFeature& feature,
                                 uint64_t begin,
                                 uint64_t count,
                                 const std::filesystem::path& name,
                                 const std::string& key);

// Encoder of the same message (packed numbers, features in name order), for
// the synthetic TFDS writer and tests.
struct TfExampleWriter {
  std::map<std::string, std::vector<Bytes>> bytes;
  std::map<std::string, std::vector<float>> floats;
  std::map<std::string, std::vector<int64_t>> int64s;
  Bytes Encode() const;
};

}  // namespace panconvert
