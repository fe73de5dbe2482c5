#include "formats/half.h"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace panconvert {
namespace {

TEST(Half, KnownValues) {
  EXPECT_EQ(HalfToFloat(0x3c00), 1.0f);
  EXPECT_EQ(HalfToFloat(0xc000), -2.0f);
  EXPECT_EQ(HalfToFloat(0x7bff), 65504.0f);
  EXPECT_EQ(HalfToFloat(0x0001), std::ldexp(1.0f, -24));
  EXPECT_EQ(HalfToFloat(0x0400), std::ldexp(1.0f, -14));
  EXPECT_TRUE(std::isinf(HalfToFloat(0x7c00)));
  EXPECT_TRUE(std::isnan(HalfToFloat(0x7e00)));
  EXPECT_EQ(HalfToFloat(18402), 7.8828125f);  // Hypersim sample value (h5py)
}

TEST(Half, EveryBitPatternRoundTrips) {
  for (uint32_t bits = 0; bits <= 0xffff; ++bits) {
    const float f = HalfToFloat(static_cast<uint16_t>(bits));
    const uint16_t back = FloatToHalf(f);
    if (std::isnan(f)) {
      EXPECT_TRUE(std::isnan(HalfToFloat(back)));
    } else {
      EXPECT_EQ(back, bits) << bits;
    }
  }
}

// Every finite or infinite half against its value computed from the
// binary16 definition in double arithmetic: (-1)^s m 2^-24 for exponent 0,
// (-1)^s (1024 + m) 2^(e - 25) otherwise.
TEST(Half, EveryHalfHasItsDefinedValue) {
  for (uint32_t bits = 0; bits <= 0xffff; ++bits) {
    const int e = static_cast<int>((bits >> 10) & 0x1f);
    const int m = static_cast<int>(bits & 0x3ff);
    if (e == 0x1f && m != 0) continue;  // NaN: BatchWidensEveryHalfExactly
    double value = e == 0 ? std::ldexp(static_cast<double>(m), -24)
                   : e == 0x1f
                       ? std::numeric_limits<double>::infinity()
                       : std::ldexp(static_cast<double>(1024 + m), e - 25);
    if (bits & 0x8000u) value = -value;
    const float expected = static_cast<float>(value);  // exact in float
    ASSERT_EQ(std::bit_cast<uint32_t>(HalfToFloat(static_cast<uint16_t>(bits))),
              std::bit_cast<uint32_t>(expected))
        << "half bits 0x" << std::hex << bits;
  }
}

TEST(Half, RoundsToNearestEven) {
  // 1 + 2^-11 lies halfway between 1 and 1 + 2^-10: ties to even (1.0).
  EXPECT_EQ(FloatToHalf(1.0f + std::ldexp(1.0f, -11)), 0x3c00);
  EXPECT_EQ(FloatToHalf(1.0f + 3 * std::ldexp(1.0f, -11)), 0x3c02);
  EXPECT_EQ(FloatToHalf(70000.0f), 0x7c00);
  EXPECT_EQ(FloatToHalf(-1e-10f), 0x8000);
  EXPECT_EQ(FloatToHalf(std::ldexp(1.0f, -25) * 3), 0x0002);  // 1.5 ulp -> 2
}

// Every one of the 65536 halves, widened by the batch conversion at two
// offsets: a finite or infinite half narrows back to its own bits, a NaN
// stays NaN with the quiet bit set and its payload kept.
TEST(Half, BatchWidensEveryHalfExactly) {
  std::vector<uint16_t> all(65536 + 5);
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<uint16_t>(i);
  for (size_t start : {size_t{0}, size_t{3}}) {
    std::vector<float> out(all.size() - start);
    HalfToFloat(all.data() + start, out.data(), out.size());
    for (size_t i = 0; i < out.size(); ++i) {
      const uint16_t half = all[start + i];
      const uint32_t bits = std::bit_cast<uint32_t>(out[i]);
      if ((half & 0x7c00u) == 0x7c00u && (half & 0x3ffu) != 0) {
        ASSERT_TRUE(std::isnan(out[i])) << std::hex << half;
        ASSERT_EQ(bits & 0x00400000u, 0x00400000u) << std::hex << half;
        ASSERT_EQ((bits >> 13) & 0x3ffu, (half & 0x3ffu) | 0x200u)
            << std::hex << half;
      } else {
        ASSERT_EQ(FloatToHalf(out[i]), half)
            << "half bits 0x" << std::hex << half;
      }
    }
  }
}

}  // namespace
}  // namespace panconvert
