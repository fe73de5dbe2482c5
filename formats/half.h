#pragma once

// IEEE 754 binary16 <-> binary32, done in our code (Hypersim HDF5 depth,
// Dynamic Replica PNGs, .npy '<f2'): exact widening, round-to-nearest-even
// narrowing, with subnormals, infinities and NaN preserved.

#include <cstddef>
#include <cstdint>

namespace panconvert {

float HalfToFloat(uint16_t bits);
// Widens n values: HalfToFloat element by element.
void HalfToFloat(const uint16_t* bits, float* out, size_t n);
uint16_t FloatToHalf(float value);

}  // namespace panconvert
