#include "core/random.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <vector>

namespace panconvert {
namespace {

// Expected values below were computed independently with Python integers
// (a line-by-line reimplementation of the header's specification, and
// hashlib.sha256 for the seeding).

TEST(SplitMix64, FirstOutputsForSeedZero) {
  SplitMix64 rng(0);
  EXPECT_EQ(rng.Next(), 0xe220a8397b1dcdafULL);
  EXPECT_EQ(rng.Next(), 0x6e789e6aa1b965f4ULL);
  EXPECT_EQ(rng.Next(), 0x06c45d188009454fULL);
  EXPECT_EQ(rng.Next(), 0xf88bb8a8724c81ecULL);
  EXPECT_EQ(rng.Next(), 0x1b39896a51a8749bULL);
}

TEST(SplitMix64, FirstOutputsForSeed1234567) {
  SplitMix64 rng(1234567);
  EXPECT_EQ(rng.Next(), 0x599ed017fb08fc85ULL);  // 6457827717110365317
  EXPECT_EQ(rng.Next(), 0x2c73f08458540fa5ULL);
  EXPECT_EQ(rng.Next(), 0x883ebce5a3f27c77ULL);
  EXPECT_EQ(rng.Next(), 0x3fbef740e9177b3fULL);
  EXPECT_EQ(rng.Next(), 0xe3b8346708cb5ecdULL);
}

TEST(SplitMix64, StateAdvancesByTheGoldenGamma) {
  SplitMix64 rng(5);
  rng.Next();
  rng.Next();
  EXPECT_EQ(rng.state(), uint64_t{5} + 2 * SplitMix64::kGoldenGamma);
}

TEST(SplitMix64, SeedStateIsLittleEndianPrefixOfSha256) {
  // int.from_bytes(sha256(seed.to_bytes(8, "little") + key).digest()[:8],
  //                "little")
  EXPECT_EQ(SplitMix64::SeedState(0, ""), 0x7a0b81a1f57055afULL);
  EXPECT_EQ(SplitMix64::SeedState(42, "megadepth/0001/pair_000017"),
            0x7a33b7357400815aULL);
  SplitMix64 rng = SplitMix64::FromSeedAndKey(42, "megadepth/0001/pair_000017");
  EXPECT_EQ(rng.Next(), 0x85d69b3a43abff02ULL);
  EXPECT_EQ(rng.Next(), 0x8a1ea33a4d263a42ULL);
  EXPECT_EQ(rng.Next(), 0x9f6d4e1dcfae539dULL);
}

TEST(SplitMix64, MappingsMatchTheReferenceImplementation) {
  const char* key = "megadepth/0001/pair_000017";
  {
    SplitMix64 rng = SplitMix64::FromSeedAndKey(42, key);
    const std::vector<int64_t> expected = {
        7, 6, -7, 10, -1, -8, 10, -7, -9, -7};
    for (int64_t value : expected) EXPECT_EQ(rng.UniformInt(-10, 10), value);
  }
  {
    SplitMix64 rng = SplitMix64::FromSeedAndKey(42, key);
    EXPECT_EQ(rng.UniformDouble(), 0.5228058831450396);
    EXPECT_EQ(rng.UniformDouble(), 0.5395299928033176);
    EXPECT_EQ(rng.UniformDouble(), 0.6227616141110783);
  }
  {
    SplitMix64 rng = SplitMix64::FromSeedAndKey(7, "k");
    const int64_t hi = (int64_t{1} << 62) + 1;
    EXPECT_EQ(rng.UniformInt(0, hi), 2737431206840792060);
    EXPECT_EQ(rng.UniformInt(0, hi), 4355983036728674995);
    EXPECT_EQ(rng.UniformInt(0, hi), 3924471056776501979);
  }
}

TEST(SplitMix64, RejectionSamplingMatchesTheReferenceImplementation) {
  // n = 2^63 + 1 rejects almost half of all draws: 8 values took 12 draws.
  SplitMix64 rng(1234567);
  const std::vector<int64_t> expected = {-2765544319744410491,
                                         -6020203825655967835,
                                         -4629991508729693377,
                                         -1418777108630911754,
                                         -4145213988526935631,
                                         -1147506660953937104,
                                         -1379565202490255460,
                                         -1059529994770171670};
  for (int64_t value : expected) {
    EXPECT_EQ(rng.UniformInt(std::numeric_limits<int64_t>::min(), 0), value);
  }
  EXPECT_EQ(rng.state(), uint64_t{1234567} + 12 * SplitMix64::kGoldenGamma);
}

TEST(SplitMix64, FullInt64RangeIsLoPlusTheRawOutput) {
  // n wraps to 0: the result is INT64_MIN + Next() modulo 2^64 (raw outputs
  // 6457827717110365317, 3203168211198807973, 9817491932198370423).
  SplitMix64 rng(1234567);
  constexpr int64_t kMin = std::numeric_limits<int64_t>::min();
  constexpr int64_t kMax = std::numeric_limits<int64_t>::max();
  EXPECT_EQ(rng.UniformInt(kMin, kMax), -2765544319744410491);
  EXPECT_EQ(rng.UniformInt(kMin, kMax), -6020203825655967835);
  EXPECT_EQ(rng.UniformInt(kMin, kMax), 594119895343594615);
}

TEST(SplitMix64, UniformIntStaysInRange) {
  SplitMix64 rng = SplitMix64::FromSeedAndKey(1, "range");
  struct Range {
    int64_t lo, hi;
  };
  const std::vector<Range> ranges = {{0, 0},
                                     {5, 5},
                                     {-3, -3},
                                     {0, 1},
                                     {-7, -2},
                                     {-5, 5},
                                     {0, 9},
                                     {1, 6},
                                     {-1000000, -1},
                                     {-2, 1000000007},
                                     {std::numeric_limits<int64_t>::min(),
                                      std::numeric_limits<int64_t>::min()},
                                     {std::numeric_limits<int64_t>::max() - 2,
                                      std::numeric_limits<int64_t>::max()},
                                     {std::numeric_limits<int64_t>::min(),
                                      std::numeric_limits<int64_t>::min() + 2}};
  for (const Range& range : ranges) {
    bool saw_lo = false, saw_hi = false;
    for (int i = 0; i < 2000; ++i) {
      const int64_t value = rng.UniformInt(range.lo, range.hi);
      ASSERT_GE(value, range.lo);
      ASSERT_LE(value, range.hi);
      saw_lo |= value == range.lo;
      saw_hi |= value == range.hi;
    }
    if (range.hi - range.lo < 100) {
      EXPECT_TRUE(saw_lo) << range.lo << ".." << range.hi;
      EXPECT_TRUE(saw_hi) << range.lo << ".." << range.hi;
    }
  }
}

TEST(SplitMix64, DegenerateRangeStillConsumesOneDraw) {
  SplitMix64 rng(9);
  EXPECT_EQ(rng.UniformInt(4, 4), 4);
  EXPECT_EQ(rng.state(), uint64_t{9} + SplitMix64::kGoldenGamma);
}

TEST(SplitMix64, InvalidArgumentsThrow) {
  SplitMix64 rng(0);
  EXPECT_THROW(rng.UniformInt(1, 0), std::invalid_argument);
  EXPECT_THROW(rng.UniformIndex(0), std::invalid_argument);
  EXPECT_THROW(rng.Bernoulli(-0.1), std::invalid_argument);
  EXPECT_THROW(rng.Bernoulli(1.5), std::invalid_argument);
  EXPECT_THROW(rng.Bernoulli(std::numeric_limits<double>::quiet_NaN()),
               std::invalid_argument);
}

double ChiSquare(const std::vector<int>& counts, double expected_per_bin) {
  double chi2 = 0.0;
  for (int count : counts) {
    const double d = count - expected_per_bin;
    chi2 += d * d / expected_per_bin;
  }
  return chi2;
}

TEST(SplitMix64, UniformIntIsRoughlyUniform) {
  // 10^5 draws; the bounds are the 99.9% quantiles of chi-square with
  // (bins - 1) degrees of freedom (fixed seed, so not flaky).
  constexpr int kDraws = 100000;
  {
    SplitMix64 rng = SplitMix64::FromSeedAndKey(2024, "chi2/0..9");
    std::vector<int> counts(10, 0);
    for (int i = 0; i < kDraws; ++i) ++counts[rng.UniformInt(0, 9)];
    EXPECT_LT(ChiSquare(counts, kDraws / 10.0), 27.88);  // df 9
  }
  {
    SplitMix64 rng = SplitMix64::FromSeedAndKey(2024, "chi2/-3..13");
    std::vector<int> counts(17, 0);
    for (int i = 0; i < kDraws; ++i) ++counts[rng.UniformInt(-3, 13) + 3];
    EXPECT_LT(ChiSquare(counts, kDraws / 17.0), 39.25);  // df 16
  }
  {
    SplitMix64 rng = SplitMix64::FromSeedAndKey(2024, "chi2/double");
    std::vector<int> counts(20, 0);
    for (int i = 0; i < kDraws; ++i) {
      const double u = rng.UniformDouble();
      ASSERT_GE(u, 0.0);
      ASSERT_LT(u, 1.0);
      ++counts[static_cast<int>(u * 20)];
    }
    EXPECT_LT(ChiSquare(counts, kDraws / 20.0), 43.82);  // df 19
  }
}

TEST(SplitMix64, BernoulliFrequencyAndEdges) {
  SplitMix64 rng = SplitMix64::FromSeedAndKey(3, "bernoulli");
  constexpr int kDraws = 100000;
  int hits = 0;
  for (int i = 0; i < kDraws; ++i) hits += rng.Bernoulli(0.3) ? 1 : 0;
  // 5 standard deviations: sqrt(n p (1 - p)) = 145.
  EXPECT_NEAR(hits, 0.3 * kDraws, 5 * 145);
  for (int i = 0; i < 1000; ++i) {
    EXPECT_FALSE(rng.Bernoulli(0.0));
    EXPECT_TRUE(rng.Bernoulli(1.0));
  }
  // One draw per call whatever p is.
  SplitMix64 a(11), b(11);
  a.Bernoulli(0.0);
  a.Bernoulli(1.0);
  b.Next();
  b.Next();
  EXPECT_EQ(a.state(), b.state());
}

TEST(SplitMix64, SameSeedAndKeyGiveTheSameSequence) {
  SplitMix64 a =
      SplitMix64::FromSeedAndKey(77, "hypersim/ai_037_002/cam_00/0012");
  SplitMix64 b =
      SplitMix64::FromSeedAndKey(77, "hypersim/ai_037_002/cam_00/0012");
  for (int i = 0; i < 1000; ++i) ASSERT_EQ(a.Next(), b.Next());
}

TEST(SplitMix64, DifferentKeyOrSeedGivesADifferentSequence) {
  const uint64_t base = SplitMix64::FromSeedAndKey(77, "sample_0").Next();
  EXPECT_NE(SplitMix64::FromSeedAndKey(77, "sample_1").Next(), base);
  EXPECT_NE(SplitMix64::FromSeedAndKey(78, "sample_0").Next(), base);
  EXPECT_NE(SplitMix64::FromSeedAndKey(77, "sample_0 ").Next(), base);
  // The key bytes follow the 8 seed bytes directly: a key is not confused
  // with a longer seed encoding.
  EXPECT_NE(SplitMix64::SeedState(0, std::string_view("\0", 1)),
            SplitMix64::SeedState(0, ""));
  SplitMix64 a = SplitMix64::FromSeedAndKey(77, "sample_0");
  SplitMix64 b = SplitMix64::FromSeedAndKey(77, "sample_1");
  int equal = 0;
  for (int i = 0; i < 1000; ++i) equal += a.Next() == b.Next() ? 1 : 0;
  EXPECT_EQ(equal, 0);
}

TEST(SplitMix64, ShuffleIsAPermutationAndDeterministic) {
  std::vector<int> a(50), b(50);
  std::iota(a.begin(), a.end(), 0);
  std::iota(b.begin(), b.end(), 0);
  SplitMix64 rng_a = SplitMix64::FromSeedAndKey(5, "shuffle");
  SplitMix64 rng_b = SplitMix64::FromSeedAndKey(5, "shuffle");
  rng_a.Shuffle(a.begin(), a.end());
  rng_b.Shuffle(b.begin(), b.end());
  EXPECT_EQ(a, b);
  std::vector<int> sorted = a;
  std::sort(sorted.begin(), sorted.end());
  std::vector<int> identity(50);
  std::iota(identity.begin(), identity.end(), 0);
  EXPECT_EQ(sorted, identity);
  EXPECT_NE(a, identity);
}

TEST(SplitMix64, ShuffleMatchesTheReferenceImplementation) {
  std::vector<int> values = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9};
  SplitMix64 rng(1234567);
  rng.Shuffle(values.begin(), values.end());
  EXPECT_EQ(values, (std::vector<int>{2, 0, 6, 1, 4, 5, 3, 8, 9, 7}));
}

}  // namespace
}  // namespace panconvert
