#include "formats/half.h"

#include <bit>
#include <cmath>

namespace panconvert {

// Branch-free, so that the batch loop below vectorises: the exponent and
// mantissa move to float32's positions, the exponent is rebiased by
// 127 - 15 (twice for Inf / NaN, whose exponent is all ones), and a zero or
// subnormal, m * 2^-24, is 2^-14 (1 + m / 1024) - 2^-14, exact in float.
float HalfToFloat(uint16_t bits) {
  constexpr uint32_t kExponent = 0x7c00u << 13;
  constexpr uint32_t kRebias = (127u - 15u) << 23;
  const uint32_t sign = (uint32_t{bits} & 0x8000u) << 16;
  const uint32_t magnitude = (uint32_t{bits} & 0x7fffu) << 13;
  const uint32_t exponent = magnitude & kExponent;
  const uint32_t normal = magnitude + kRebias;
  // NaN comes out quiet (payload kept), as the F16C instruction and
  // numpy's float16 -> float32 give it.
  const uint32_t quiet = (magnitude & ~kExponent) != 0 ? 0x00400000u : 0u;
  const uint32_t special = (normal + kRebias) | quiet;
  const float two_to_minus_14 = std::bit_cast<float>(113u << 23);
  const uint32_t small = std::bit_cast<uint32_t>(
      std::bit_cast<float>(magnitude + (113u << 23)) - two_to_minus_14);
  // Selected with masks: a conditional would move the float subtraction into
  // a branch, which the compiler then cannot vectorise.
  const uint32_t is_special = 0u - static_cast<uint32_t>(exponent == kExponent);
  const uint32_t is_small = 0u - static_cast<uint32_t>(exponent == 0);
  const uint32_t widened = (special & is_special) | (small & is_small) |
                           (normal & ~(is_special | is_small));
  return std::bit_cast<float>(sign | widened);
}

void HalfToFloat(const uint16_t* bits, float* out, size_t n) {
  for (size_t i = 0; i < n; ++i) out[i] = HalfToFloat(bits[i]);
}

uint16_t FloatToHalf(float value) {
  const uint32_t f = std::bit_cast<uint32_t>(value);
  const uint16_t sign = static_cast<uint16_t>((f >> 16) & 0x8000u);
  const uint32_t abs = f & 0x7fffffffu;
  if (abs >= 0x7f800000u) {  // Inf or NaN (keep a quiet NaN payload bit)
    const uint16_t nan_bits =
        abs > 0x7f800000u ? 0x200u | ((abs >> 13) & 0x3ffu) : 0;
    return static_cast<uint16_t>(sign | 0x7c00u | nan_bits);
  }
  if (abs >= 0x477ff000u) {  // rounds to >= 65520: overflow to Inf
    return static_cast<uint16_t>(sign | 0x7c00u);
  }
  if (abs < 0x38800000u) {  // below the smallest normal half (2^-14)
    // Subnormal half: value / 2^-24, rounded to nearest even.
    const float scaled =
        std::bit_cast<float>(abs) * 16777216.0f;   // * 2^24, exact
    const float rounded = std::nearbyint(scaled);  // default mode: ties to even
    return static_cast<uint16_t>(sign | static_cast<uint16_t>(rounded));
  }
  // Normal: rebias exponent, round mantissa from 23 to 10 bits (ties to even).
  const uint32_t mantissa_lsb = (abs >> 13) & 1u;
  const uint32_t rounded = abs + 0xfffu + mantissa_lsb;
  return static_cast<uint16_t>(sign | ((rounded - 0x38000000u) >> 13));
}

}  // namespace panconvert
