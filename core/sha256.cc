#include "core/sha256.h"

#include <algorithm>
#include <cstring>

#if defined(__x86_64__)
#include <cpuid.h>
#include <immintrin.h>
#endif

namespace panconvert {
namespace {

// FIPS 180-4 §4.2.2: first 32 bits of the fractional parts of the cube roots
// of the first 64 primes.
constexpr uint32_t kRoundConstants[64] = {
    0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1,
    0x923f82a4, 0xab1c5ed5, 0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3,
    0x72be5d74, 0x80deb1fe, 0x9bdc06a7, 0xc19bf174, 0xe49b69c1, 0xefbe4786,
    0x0fc19dc6, 0x240ca1cc, 0x2de92c6f, 0x4a7484aa, 0x5cb0a9dc, 0x76f988da,
    0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7, 0xc6e00bf3, 0xd5a79147,
    0x06ca6351, 0x14292967, 0x27b70a85, 0x2e1b2138, 0x4d2c6dfc, 0x53380d13,
    0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85, 0xa2bfe8a1, 0xa81a664b,
    0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070,
    0x19a4c116, 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a,
    0x5b9cca4f, 0x682e6ff3, 0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208,
    0x90befffa, 0xa4506ceb, 0xbef9a3f7, 0xc67178f2};

// FIPS 180-4 §5.3.3: first 32 bits of the fractional parts of the square
// roots of the first 8 primes.
constexpr std::array<uint32_t, 8> kInitialState = {0x6a09e667,
                                                   0xbb67ae85,
                                                   0x3c6ef372,
                                                   0xa54ff53a,
                                                   0x510e527f,
                                                   0x9b05688c,
                                                   0x1f83d9ab,
                                                   0x5be0cd19};

inline uint32_t RotateRight(uint32_t x, int n) {
  return (x >> n) | (x << (32 - n));
}

inline uint32_t LoadBigEndian32(const uint8_t* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) |
         (uint32_t{p[2]} << 8) | uint32_t{p[3]};
}

inline void StoreBigEndian32(uint32_t x, uint8_t* p) {
  p[0] = static_cast<uint8_t>(x >> 24);
  p[1] = static_cast<uint8_t>(x >> 16);
  p[2] = static_cast<uint8_t>(x >> 8);
  p[3] = static_cast<uint8_t>(x);
}

// FIPS 180-4 §4.1.2 functions.
inline uint32_t BigSigma0(uint32_t x) {
  return RotateRight(x, 2) ^ RotateRight(x, 13) ^ RotateRight(x, 22);
}
inline uint32_t BigSigma1(uint32_t x) {
  return RotateRight(x, 6) ^ RotateRight(x, 11) ^ RotateRight(x, 25);
}
inline uint32_t SmallSigma0(uint32_t x) {
  return RotateRight(x, 7) ^ RotateRight(x, 18) ^ (x >> 3);
}
inline uint32_t SmallSigma1(uint32_t x) {
  return RotateRight(x, 17) ^ RotateRight(x, 19) ^ (x >> 10);
}
inline uint32_t Choose(uint32_t x, uint32_t y, uint32_t z) {
  return z ^ (x & (y ^ z));  // (x & y) ^ (~x & z)
}
inline uint32_t Majority(uint32_t x, uint32_t y, uint32_t z) {
  return (x & y) | (z & (x | y));  // (x & y) ^ (x & z) ^ (y & z)
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define PANCONVERT_HAVE_SHA_NI 1

// The SHA extensions (SHA-NI: Intel since Goldmont / Ice Lake, AMD since
// Zen): two rounds per SHA256RNDS2 on the state held as ABEF / CDGH, and the
// message schedule by SHA256MSG1 / MSG2 (Intel, "New Instructions
// Supporting the Secure Hash Algorithm on Intel Architecture Processors",
// 2013). About 4x the portable code; the digests are the same (checked
// against it on random messages in sha256_test.cc).
__attribute__((target("sha,sse4.1"))) void CompressShaNi(uint32_t* state,
                                                         const uint8_t* blocks,
                                                         size_t num_blocks) {
  // Byte order: each 32-bit word of the block is big-endian.
  const __m128i byte_swap =
      _mm_set_epi64x(0x0c0d0e0f08090a0bULL, 0x0405060700010203ULL);
  __m128i tmp = _mm_loadu_si128(reinterpret_cast<const __m128i*>(state));
  __m128i state1 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(state + 4));
  tmp = _mm_shuffle_epi32(tmp, 0xB1);                // CDAB
  state1 = _mm_shuffle_epi32(state1, 0x1B);          // EFGH
  __m128i state0 = _mm_alignr_epi8(tmp, state1, 8);  // ABEF
  state1 = _mm_blend_epi16(state1, tmp, 0xF0);       // CDGH

  for (size_t block = 0; block < num_blocks; ++block, blocks += 64) {
    const __m128i abef_save = state0;
    const __m128i cdgh_save = state1;
    __m128i msg[4];
    // 16 groups of 4 rounds; msg[g % 4] holds W[4g .. 4g + 3]. Fully
    // unrolled, the indices are constants and msg lives in registers; as a
    // loop, msg went through the stack on the SHA256RNDS2 dependency chain
    // (900 MB/s instead of 1.5 GB/s).
#pragma GCC unroll 16
    for (int g = 0; g < 16; ++g) {
      __m128i& cur = msg[g % 4];
      if (g < 4) {
        cur = _mm_shuffle_epi8(
            _mm_loadu_si128(reinterpret_cast<const __m128i*>(blocks + 16 * g)),
            byte_swap);
      }
      __m128i m = _mm_add_epi32(
          cur,
          _mm_loadu_si128(
              reinterpret_cast<const __m128i*>(kRoundConstants + 4 * g)));
      state1 = _mm_sha256rnds2_epu32(state1, state0, m);
      if (g >= 3 && g <= 14) {
        // W[4g + 4 .. 4g + 7] from W[4g + 4 - 16 ..] (msg1 done two groups
        // earlier), W[4g + 4 - 7 ..] (alignr) and W[4g ..] (msg2).
        __m128i& next = msg[(g + 1) % 4];
        const __m128i& prev = msg[(g + 3) % 4];
        next = _mm_add_epi32(next, _mm_alignr_epi8(cur, prev, 4));
        next = _mm_sha256msg2_epu32(next, cur);
      }
      m = _mm_shuffle_epi32(m, 0x0E);
      state0 = _mm_sha256rnds2_epu32(state0, state1, m);
      if (g >= 1 && g <= 12) {
        __m128i& prev = msg[(g + 3) % 4];
        prev = _mm_sha256msg1_epu32(prev, cur);
      }
    }
    state0 = _mm_add_epi32(state0, abef_save);
    state1 = _mm_add_epi32(state1, cdgh_save);
  }
  tmp = _mm_shuffle_epi32(state0, 0x1B);        // FEBA
  state1 = _mm_shuffle_epi32(state1, 0xB1);     // DCHG
  state0 = _mm_blend_epi16(tmp, state1, 0xF0);  // DCBA
  state1 = _mm_alignr_epi8(state1, tmp, 8);     // HGFE
  _mm_storeu_si128(reinterpret_cast<__m128i*>(state), state0);
  _mm_storeu_si128(reinterpret_cast<__m128i*>(state + 4), state1);
}

bool CpuHasShaNi() {
  unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
  if (!__get_cpuid(1, &eax, &ebx, &ecx, &edx)) return false;
  const bool ssse3 = ecx & (1u << 9);
  const bool sse41 = ecx & (1u << 19);
  if (!__get_cpuid_count(7, 0, &eax, &ebx, &ecx, &edx)) return false;
  const bool sha = ebx & (1u << 29);
  return ssse3 && sse41 && sha;
}

bool ShaNiAvailable() {
  static const bool available = CpuHasShaNi();
  return available;
}

bool& UseShaNi() {
  static bool use = ShaNiAvailable();
  return use;
}
#endif

}  // namespace

namespace internal {

bool UseShaExtensionsForTesting(bool use) {
#ifdef PANCONVERT_HAVE_SHA_NI
  UseShaNi() = use && ShaNiAvailable();
  return UseShaNi();
#else
  (void)use;
  return false;
#endif
}

}  // namespace internal

Sha256::Sha256() { Reset(); }

void Sha256::Reset() {
  state_ = kInitialState;
  buffered_ = 0;
  total_bytes_ = 0;
}

// FIPS 180-4 §6.2.2. The message schedule is kept as a 16-word ring; the
// round loop is unrolled by 8 so that the variable renaming a..h is done by
// the compiler instead of by moves.
void Sha256::Compress(const uint8_t* blocks, size_t num_blocks) {
#ifdef PANCONVERT_HAVE_SHA_NI
  if (UseShaNi()) {
    CompressShaNi(state_.data(), blocks, num_blocks);
    return;
  }
#endif
  uint32_t s0 = state_[0], s1 = state_[1], s2 = state_[2], s3 = state_[3];
  uint32_t s4 = state_[4], s5 = state_[5], s6 = state_[6], s7 = state_[7];
  for (size_t block = 0; block < num_blocks; ++block, blocks += 64) {
    uint32_t w[16];
    for (int i = 0; i < 16; ++i) w[i] = LoadBigEndian32(blocks + 4 * i);
    uint32_t a = s0, b = s1, c = s2, d = s3, e = s4, f = s5, g = s6, h = s7;

#define PANCONVERT_SHA256_ROUND(a, b, c, d, e, f, g, h, i, wi)        \
  do {                                                                \
    const uint32_t t1 =                                               \
        h + BigSigma1(e) + Choose(e, f, g) + kRoundConstants[i] + wi; \
    const uint32_t t2 = BigSigma0(a) + Majority(a, b, c);             \
    d += t1;                                                          \
    h = t1 + t2;                                                      \
  } while (false)

    for (int i = 0; i < 16; i += 8) {
      PANCONVERT_SHA256_ROUND(a, b, c, d, e, f, g, h, i + 0, w[i + 0]);
      PANCONVERT_SHA256_ROUND(h, a, b, c, d, e, f, g, i + 1, w[i + 1]);
      PANCONVERT_SHA256_ROUND(g, h, a, b, c, d, e, f, i + 2, w[i + 2]);
      PANCONVERT_SHA256_ROUND(f, g, h, a, b, c, d, e, i + 3, w[i + 3]);
      PANCONVERT_SHA256_ROUND(e, f, g, h, a, b, c, d, i + 4, w[i + 4]);
      PANCONVERT_SHA256_ROUND(d, e, f, g, h, a, b, c, i + 5, w[i + 5]);
      PANCONVERT_SHA256_ROUND(c, d, e, f, g, h, a, b, i + 6, w[i + 6]);
      PANCONVERT_SHA256_ROUND(b, c, d, e, f, g, h, a, i + 7, w[i + 7]);
    }
    // W_t = sigma1(W_{t-2}) + W_{t-7} + sigma0(W_{t-15}) + W_{t-16}, in place
    // in the ring: w[j & 15] holds W_{t-16} before the update.
#define PANCONVERT_SHA256_SCHEDULE(j)                                 \
  (w[(j)&15] += SmallSigma1(w[((j) + 14) & 15]) + w[((j) + 9) & 15] + \
                SmallSigma0(w[((j) + 1) & 15]))
    for (int i = 16; i < 64; i += 8) {
      PANCONVERT_SHA256_ROUND(
          a, b, c, d, e, f, g, h, i + 0, PANCONVERT_SHA256_SCHEDULE(i + 0));
      PANCONVERT_SHA256_ROUND(
          h, a, b, c, d, e, f, g, i + 1, PANCONVERT_SHA256_SCHEDULE(i + 1));
      PANCONVERT_SHA256_ROUND(
          g, h, a, b, c, d, e, f, i + 2, PANCONVERT_SHA256_SCHEDULE(i + 2));
      PANCONVERT_SHA256_ROUND(
          f, g, h, a, b, c, d, e, i + 3, PANCONVERT_SHA256_SCHEDULE(i + 3));
      PANCONVERT_SHA256_ROUND(
          e, f, g, h, a, b, c, d, i + 4, PANCONVERT_SHA256_SCHEDULE(i + 4));
      PANCONVERT_SHA256_ROUND(
          d, e, f, g, h, a, b, c, i + 5, PANCONVERT_SHA256_SCHEDULE(i + 5));
      PANCONVERT_SHA256_ROUND(
          c, d, e, f, g, h, a, b, i + 6, PANCONVERT_SHA256_SCHEDULE(i + 6));
      PANCONVERT_SHA256_ROUND(
          b, c, d, e, f, g, h, a, i + 7, PANCONVERT_SHA256_SCHEDULE(i + 7));
    }
#undef PANCONVERT_SHA256_SCHEDULE
#undef PANCONVERT_SHA256_ROUND

    s0 += a;
    s1 += b;
    s2 += c;
    s3 += d;
    s4 += e;
    s5 += f;
    s6 += g;
    s7 += h;
  }
  state_ = {s0, s1, s2, s3, s4, s5, s6, s7};
}

void Sha256::Update(const void* data, size_t size) {
  if (size == 0) return;
  const auto* bytes = static_cast<const uint8_t*>(data);
  total_bytes_ += size;
  if (buffered_ > 0) {
    const size_t take = std::min(size, buffer_.size() - buffered_);
    std::memcpy(buffer_.data() + buffered_, bytes, take);
    buffered_ += take;
    bytes += take;
    size -= take;
    if (buffered_ < buffer_.size()) return;
    Compress(buffer_.data(), 1);
    buffered_ = 0;
  }
  const size_t whole_blocks = size / 64;
  if (whole_blocks > 0) {
    Compress(bytes, whole_blocks);
    bytes += 64 * whole_blocks;
    size -= 64 * whole_blocks;
  }
  if (size > 0) {
    std::memcpy(buffer_.data(), bytes, size);
    buffered_ = size;
  }
}

Sha256Digest Sha256::Finish() {
  // FIPS 180-4 §5.1.1: append 0x80, zeros to 56 mod 64, then the message
  // length in bits as a 64-bit big-endian integer.
  const uint64_t bit_length = total_bytes_ * 8;
  buffer_[buffered_++] = 0x80;
  if (buffered_ > 56) {
    std::memset(buffer_.data() + buffered_, 0, 64 - buffered_);
    Compress(buffer_.data(), 1);
    buffered_ = 0;
  }
  std::memset(buffer_.data() + buffered_, 0, 56 - buffered_);
  for (int i = 0; i < 8; ++i) {
    buffer_[56 + i] = static_cast<uint8_t>(bit_length >> (56 - 8 * i));
  }
  Compress(buffer_.data(), 1);

  Sha256Digest digest;
  for (int i = 0; i < 8; ++i)
    StoreBigEndian32(state_[i], digest.data() + 4 * i);
  Reset();
  return digest;
}

std::string Sha256DigestHex(const Sha256Digest& digest) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string hex(2 * digest.size(), '0');
  for (size_t i = 0; i < digest.size(); ++i) {
    hex[2 * i] = kHex[digest[i] >> 4];
    hex[2 * i + 1] = kHex[digest[i] & 0xf];
  }
  return hex;
}

std::string Sha256Hex(std::string_view bytes) {
  Sha256 hasher;
  hasher.Update(bytes);
  return Sha256DigestHex(hasher.Finish());
}

}  // namespace panconvert
