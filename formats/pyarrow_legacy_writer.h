#pragma once

// The writer of pyarrow's legacy serialisation (formats/pyarrow_legacy.h)
// for the objects CVO stores: the same bytes pyarrow 3..11 writes, up to the
// placement of flatbuffer tables (which any flatbuffers reader accepts; see
// docs/datasets/cvo.md). The synthetic CVO dataset and the tests use it.

#include "formats/pyarrow_legacy.h"

namespace panconvert {

Bytes SerializeLegacyNdarray(LegacyDType dtype,
                             const std::vector<int64_t>& shape,
                             ByteSpan data);
Bytes SerializeLegacyIntList(const std::vector<int64_t>& values);
Bytes SerializeLegacyStringList(const std::vector<std::string>& values);

}  // namespace panconvert
