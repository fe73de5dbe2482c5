#include "core/random.h"

#include "core/check.h"
#include "core/sha256.h"

#include <limits>

namespace panconvert {

uint64_t SplitMix64::SeedState(uint64_t seed, std::string_view key) {
  uint8_t seed_bytes[8];
  for (int i = 0; i < 8; ++i) {
    seed_bytes[i] = static_cast<uint8_t>(seed >> (8 * i));
  }
  Sha256 hasher;
  hasher.Update(seed_bytes, sizeof(seed_bytes));
  hasher.Update(key);
  const Sha256Digest digest = hasher.Finish();
  uint64_t state = 0;
  for (int i = 0; i < 8; ++i) state |= uint64_t{digest[i]} << (8 * i);
  return state;
}

SplitMix64 SplitMix64::FromSeedAndKey(uint64_t seed, std::string_view key) {
  return SplitMix64(SeedState(seed, key));
}

bool SplitMix64::Bernoulli(double p) {
  PANCONVERT_CHECK_MSG(p >= 0.0 && p <= 1.0,
                       "Bernoulli probability must be in [0, 1], got " << p);
  return UniformDouble() < p;
}

uint64_t SplitMix64::UniformBelow(uint64_t n) {
  if (n == 0) return Next();  // the full range 2^64
  // r = 2^64 mod n, computed as (2^64 - n) mod n in 64-bit arithmetic.
  const uint64_t r = (0 - n) % n;
  // Accept x < 2^64 - r, i.e. x <= max - r: exactly (2^64 - r) / n copies of
  // each residue.
  const uint64_t accept_max = std::numeric_limits<uint64_t>::max() - r;
  uint64_t x = Next();
  while (x > accept_max) x = Next();
  return x % n;
}

int64_t SplitMix64::UniformInt(int64_t lo, int64_t hi) {
  PANCONVERT_CHECK_MSG(
      lo <= hi, "UniformInt needs lo <= hi, got [" << lo << ", " << hi << "]");
  // Offsets in two's complement arithmetic modulo 2^64 (well defined for
  // unsigned types); n wraps to 0 for the full int64 range.
  const uint64_t n =
      static_cast<uint64_t>(hi) - static_cast<uint64_t>(lo) + uint64_t{1};
  const uint64_t offset = UniformBelow(n);
  return static_cast<int64_t>(static_cast<uint64_t>(lo) + offset);
}

uint64_t SplitMix64::UniformIndex(uint64_t n) {
  PANCONVERT_CHECK_MSG(n > 0, "UniformIndex needs n >= 1");
  return UniformBelow(n);
}

}  // namespace panconvert
