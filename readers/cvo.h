#pragma once
// CVO (AccFlow, mulns/AccFlow): 7-frame synthetic videos in two LMDB files,
// cvo_train.lmdb and cvo_test.lmdb, whose values are numpy arrays stored with
// pyarrow's legacy serialisation (pa.serialize, removed from pyarrow 12).
// The reader opens the LMDB files with liblmdb and decodes that
// serialisation natively (the subset CVO uses: one numeric ndarray per value,
// and lists of ints or strings for the bookkeeping keys).
// Docs: docs/datasets/cvo.md.

#include "core/camera.h"
#include "formats/binary_io.h"
#include "readers/legacy_reader.h"
#include "synth/synth_scene.h"

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace panconvert {

const DatasetReader& CvoReader();

// ---------------------------------------------------------------------------
// pyarrow's legacy serialisation (pyarrow 0.x .. 11: SerializedPyObject::
// WriteTo in cpp/src/arrow/python/serialize.cc). Exposed for the tests.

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

// The writers of the synth dataset: the same bytes pyarrow 3..11 writes for
// these objects, up to the placement of flatbuffer tables (which any
// flatbuffers reader accepts; see docs/datasets/cvo.md).
Bytes SerializeLegacyNdarray(LegacyDType dtype,
                             const std::vector<int64_t>& shape,
                             ByteSpan data);
Bytes SerializeLegacyIntList(const std::vector<int64_t>& values);
Bytes SerializeLegacyStringList(const std::vector<std::string>& values);

// ---------------------------------------------------------------------------
// The synth dataset (for the tests): 128x128 frames instead of CVO's 512x512
// (the reader relies on no intrinsics), 7 frames per video, this camera and
// this motion.
inline constexpr int kCvoSynthSize = 128;
inline constexpr int kCvoFrames = 7;
PinholeCamera CvoSynthCamera();
SynthTrajectoryOptions CvoSynthMotion();
// The trajectory SynthTrajectory draws for video `index` of `split`
// ("train" videos 0.., "test" videos 1000..).
int CvoSynthSequence(const std::string& split, int index);

}  // namespace panconvert
