#pragma once

// The project's one named random generator (DESIGN.md §2, Randomness):
// SplitMix64 (Steele, Lea and Flood, "Fast splittable pseudorandom number
// generators", OOPSLA 2014), seeded from SHA-256 of (seed, key), with explicit
// integer mappings into ranges. Every mapping is specified below bit for bit,
// so a sequence can be reproduced in any language (e.g. Python integers); the
// std:: distributions and std::shuffle are never used because their outputs
// differ between standard libraries.
//
// Seeding (SplitMix64::FromSeedAndKey):
//   message = the 8 bytes of `seed` in little-endian order, followed by the
//             bytes of `key` as given (UTF-8 for text keys; no terminator, no
//             length prefix);
//   digest  = SHA-256(message) (core/sha256.h);
//   state   = digest[0] | digest[1] << 8 | ... | digest[7] << 56
//             (the first 8 digest bytes read as a little-endian uint64).
//   Python: int.from_bytes(hashlib.sha256(seed.to_bytes(8, "little") +
//           key.encode()).digest()[:8], "little").
//
// Step (SplitMix64::Next), all arithmetic modulo 2^64:
//   state += 0x9E3779B97F4A7C15
//   z = state
//   z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9
//   z = (z ^ (z >> 27)) * 0x94D049BB133111EB
//   return z ^ (z >> 31)
//
// Mappings (each consumes the draws stated, nothing else):
//   UniformDouble(): (Next() >> 11) * 2^-53, in [0, 1); one draw.
//   Bernoulli(p):    UniformDouble() < p; exactly one draw for every p in
//                    [0, 1] (p = 0 is always false, p = 1 always true).
//   UniformInt(lo, hi), lo <= hi, inclusive: n = hi - lo + 1 computed modulo
//                    2^64. If n == 0 (the full 64-bit range) the result is
//                    lo + Next(). Otherwise, with r = 2^64 mod n, draw
//                    x = Next() until x < 2^64 - r (rejecting the top r
//                    values, so that the accepted values are a whole number
//                    of copies of [0, n)) and return lo + (x mod n). Unbiased;
//                    the expected number of draws is below 2.
//   UniformIndex(n): UniformInt(0, n - 1) for n >= 1.
//   Shuffle:         Fisher-Yates from the back: for i = size-1 down to 1,
//                    swap element i with element UniformIndex(i + 1).

#include <cstdint>
#include <string_view>
#include <utility>

namespace panconvert {

class SplitMix64 {
 public:
  static constexpr uint64_t kGoldenGamma = 0x9E3779B97F4A7C15ULL;
  static constexpr uint64_t kMix1 = 0xBF58476D1CE4E5B9ULL;
  static constexpr uint64_t kMix2 = 0x94D049BB133111EBULL;

  // Starts from the raw 64-bit state (the first Next() advances it first).
  explicit SplitMix64(uint64_t state) : state_(state) {}

  // The generator for (seed, key) as specified in the header comment. Use a
  // sample's key (e.g. its shard member name) so that each sample's draws do
  // not depend on the processing order.
  static SplitMix64 FromSeedAndKey(uint64_t seed, std::string_view key);

  // The initial state FromSeedAndKey uses.
  static uint64_t SeedState(uint64_t seed, std::string_view key);

  uint64_t Next() {
    state_ += kGoldenGamma;
    uint64_t z = state_;
    z = (z ^ (z >> 30)) * kMix1;
    z = (z ^ (z >> 27)) * kMix2;
    return z ^ (z >> 31);
  }

  uint64_t state() const { return state_; }

  // Uniform in [0, 1) on the 2^53 multiples of 2^-53.
  double UniformDouble() {
    return static_cast<double>(Next() >> 11) * 0x1.0p-53;
  }

  // True with probability p (exactly p rounded to a multiple of 2^-53).
  // Throws std::invalid_argument unless 0 <= p <= 1.
  bool Bernoulli(double p);

  // Uniform integer in [lo, hi], inclusive, unbiased (rejection sampling).
  // Throws std::invalid_argument when lo > hi.
  int64_t UniformInt(int64_t lo, int64_t hi);

  // Uniform integer in [0, n - 1]. Throws std::invalid_argument when n == 0.
  uint64_t UniformIndex(uint64_t n);

  // Fisher-Yates shuffle of [first, last) (random-access iterators).
  template <class RandomIt>
  void Shuffle(RandomIt first, RandomIt last) {
    const auto size = static_cast<uint64_t>(last - first);
    for (uint64_t i = size; i > 1; --i) {
      const uint64_t j = UniformIndex(i);
      using std::swap;
      swap(first[i - 1], first[j]);
    }
  }

 private:
  // Uniform in [0, n - 1] for n >= 1 (n == 0 means 2^64: any value).
  uint64_t UniformBelow(uint64_t n);

  uint64_t state_;
};

}  // namespace panconvert
