#include "formats/half.h"

#include <bit>
#include <cmath>

namespace panconvert {

float HalfToFloat(uint16_t bits) {
  const uint32_t sign = (uint32_t{bits} & 0x8000u) << 16;
  const uint32_t exponent = (bits >> 10) & 0x1f;
  const uint32_t mantissa = bits & 0x3ffu;
  if (exponent == 0x1f) {  // Inf / NaN
    // NaN comes out quiet (payload kept), as the F16C instruction and
    // numpy's float16 -> float32 give it.
    const uint32_t quiet = mantissa != 0 ? 0x00400000u : 0u;
    return std::bit_cast<float>(sign | 0x7f800000u | quiet | (mantissa << 13));
  }
  if (exponent == 0) {
    // Zero or subnormal: mantissa * 2^-24, exact in float.
    const float magnitude = std::ldexp(static_cast<float>(mantissa), -24);
    return sign ? -magnitude : magnitude;
  }
  return std::bit_cast<float>(sign | ((exponent + 112) << 23) |
                              (mantissa << 13));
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
