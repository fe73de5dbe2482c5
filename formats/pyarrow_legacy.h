#pragma once

// pyarrow's legacy serialisation (pa.serialize, pyarrow 0.x .. 11, removed
// from pyarrow 12: SerializedPyObject::WriteTo in
// cpp/src/arrow/python/serialize.cc), decoded natively: the subset CVO's
// LMDB values use (one numeric ndarray per value, and lists of ints or
// strings for the bookkeeping keys). docs/datasets/cvo.md.

#include "formats/binary_io.h"

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace panconvert {

// Thrown by the parsers with the reason; the reader rethrows it as a
// FileError naming the LMDB file and key.
class LegacyFormatError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The numpy dtypes pyarrow serialises natively (AppendArray in
// serialize.cc); every other dtype goes through pickle callbacks.
enum class LegacyDType {
  kInt8,
  kUint8,
  kInt16,
  kUint16,
  kInt32,
  kUint32,
  kInt64,
  kUint64,
  kFloat16,
  kFloat32,
  kFloat64,
};
int LegacyDTypeSize(LegacyDType dtype);
const char* LegacyDTypeName(LegacyDType dtype);

// One numpy array, row-major; `data` points into the parsed bytes.
struct LegacyNdarray {
  LegacyDType dtype = LegacyDType::kUint8;
  std::vector<int64_t> shape;
  ByteSpan data;
};

// Parses pa.serialize(ndarray).to_buffer(): the four int32 counts, the
// Arrow IPC stream (schema + record batch of the dense union that says "one
// ndarray, index 0" + end-of-stream), then the ndarray as an Arrow IPC
// Tensor message at a 64-byte boundary. Every offset and length is checked
// against `bytes`; throws LegacyFormatError on anything else (another
// Python object, a non-row-major tensor, truncation, bad flatbuffers).
LegacyNdarray ParseLegacyNdarray(ByteSpan bytes);

// pa.deserialize of a list of Python ints (CVO's __samples__).
std::vector<int64_t> ParseLegacyIntList(ByteSpan bytes);
// pa.deserialize of a list of Python str (CVO's __keys__, __valid_keys__).
std::vector<std::string> ParseLegacyStringList(ByteSpan bytes);

}  // namespace panconvert
