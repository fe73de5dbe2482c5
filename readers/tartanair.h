#pragma once

// TartanAir: reader of the native layout (docs/datasets/tartanair.md; its
// synthetic generator: synth/tartanair.h).

#include "readers/reader.h"

namespace panconvert {

const Reader& TartanAirReader();

}  // namespace panconvert
