#pragma once

// IEEE 754 binary16 <-> binary32, done in our code (Hypersim HDF5 depth,
// Dynamic Replica PNGs, .npy '<f2'): exact widening, round-to-nearest-even
// narrowing, with subnormals, infinities and NaN preserved.

#include <cstdint>

namespace panconvert {

float HalfToFloat(uint16_t bits);
uint16_t FloatToHalf(float value);

}  // namespace panconvert
