#pragma once

// IEEE 754 binary16 <-> binary32, done in our code (Hypersim HDF5 depth,
// Dynamic Replica PNGs, .npy '<f2'): exact widening, round-to-nearest-even
// narrowing, with subnormals, infinities and NaN preserved.

#include <cstddef>
#include <cstdint>

namespace panconvert {

float HalfToFloat(uint16_t bits);
// Widens n values; the same results as HalfToFloat element by element, with
// F16C instructions where the processor has them (Hypersim depth maps are
// 786k halves each).
void HalfToFloat(const uint16_t* bits, float* out, size_t n);
uint16_t FloatToHalf(float value);

}  // namespace panconvert
