#pragma once
// CVO (AccFlow, mulns/AccFlow): 7-frame synthetic videos in two LMDB files,
// cvo_train.lmdb and cvo_test.lmdb, whose values are numpy arrays stored with
// pyarrow's legacy serialisation (pa.serialize, removed from pyarrow 12).
// The reader opens the LMDB files with liblmdb and decodes that
// serialisation natively (formats/pyarrow_legacy.h).
// Docs: docs/datasets/cvo.md.

#include "readers/reader.h"

namespace panconvert {

const Reader& CvoReader();

}  // namespace panconvert
