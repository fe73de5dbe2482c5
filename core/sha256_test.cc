#include "core/sha256.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <string>

namespace panconvert {
namespace {

// FIPS 180-4 examples (NIST CSRC "SHA256.pdf" and the SHAVS short/long
// messages).
TEST(Sha256, EmptyMessage) {
  EXPECT_EQ(Sha256Hex(""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
}

TEST(Sha256, Abc) {
  EXPECT_EQ(Sha256Hex("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(Sha256, TwoBlockMessage448Bits) {
  EXPECT_EQ(
      Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
      "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
}

TEST(Sha256, Message896Bits) {
  EXPECT_EQ(
      Sha256Hex("abcdefghbcdefghicdefghijdefghijkefghijklfghijklmghijklmnhijklm"
                "noijklmnopjklmnopqklmnopqrlmnopqrsmnopqrstnopqrstu"),
      "cf5b16a778af8380036ce59e7b0492370b249b11e8f07a51afac45037afee9d1");
}

TEST(Sha256, OneMillionA) {
  const std::string expected =
      "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0";
  EXPECT_EQ(Sha256Hex(std::string(1000000, 'a')), expected);
  // The same message fed in odd-sized pieces.
  Sha256 hasher;
  const std::string piece(997, 'a');
  size_t remaining = 1000000;
  while (remaining > 0) {
    const size_t n = std::min(remaining, piece.size());
    hasher.Update(piece.data(), n);
    remaining -= n;
  }
  EXPECT_EQ(Sha256DigestHex(hasher.Finish()), expected);
}

std::string TestMessage(size_t size) {
  std::string message(size, '\0');
  for (size_t i = 0; i < size; ++i) {
    message[i] = static_cast<char>((i * 131 + 7) & 255);
  }
  return message;
}

TEST(Sha256, ChunkedUpdatesAtEverySplitPointEqualOneShot) {
  const std::string message = TestMessage(200);
  const std::string one_shot = Sha256Hex(message);
  // Reference digest computed with Python's hashlib.sha256.
  EXPECT_EQ(one_shot,
            "78bbb470b40e45fffa0526d26567d7d3887d082518e712cc05d0a8f4903e231b");
  for (size_t split = 0; split <= message.size(); ++split) {
    Sha256 hasher;
    hasher.Update(std::string_view(message).substr(0, split));
    hasher.Update(std::string_view(message).substr(split));
    EXPECT_EQ(Sha256DigestHex(hasher.Finish()), one_shot) << "split " << split;
  }
}

TEST(Sha256, ThreeWaySplitsEqualOneShot) {
  const std::string message = TestMessage(200);
  const std::string one_shot = Sha256Hex(message);
  for (size_t first = 0; first <= message.size(); first += 7) {
    for (size_t second = first; second <= message.size(); ++second) {
      Sha256 hasher;
      hasher.Update(message.data(), first);
      hasher.Update(message.data() + first, second - first);
      hasher.Update(message.data() + second, message.size() - second);
      ASSERT_EQ(Sha256DigestHex(hasher.Finish()), one_shot)
          << "splits " << first << ", " << second;
    }
  }
}

TEST(Sha256, ByteAtATimeEqualsOneShot) {
  const std::string message = TestMessage(200);
  Sha256 hasher;
  for (char c : message) hasher.Update(&c, 1);
  EXPECT_EQ(Sha256DigestHex(hasher.Finish()), Sha256Hex(message));
}

TEST(Sha256, EveryLengthAroundThePaddingBoundaries) {
  // SHA-256 of the concatenated hex digests of the prefixes of length 0..199
  // (covers 55, 56, 63, 64, 119, 120, ... bytes); reference from hashlib.
  const std::string message = TestMessage(200);
  std::string concatenated;
  for (size_t n = 0; n < message.size(); ++n) {
    concatenated += Sha256Hex(std::string_view(message).substr(0, n));
  }
  EXPECT_EQ(Sha256Hex(concatenated),
            "dfdc8923baef40580ee9d3c578eb9af1d96fef8a86647ce21c6577279227b813");
}

TEST(Sha256, FinishResetsToTheEmptyMessage) {
  Sha256 hasher;
  hasher.Update("abc");
  EXPECT_EQ(Sha256DigestHex(hasher.Finish()), Sha256Hex("abc"));
  EXPECT_EQ(Sha256DigestHex(hasher.Finish()), Sha256Hex(""));
  hasher.Update("ab");
  hasher.Reset();
  hasher.Update("abc");
  EXPECT_EQ(Sha256DigestHex(hasher.Finish()), Sha256Hex("abc"));
}

TEST(Sha256, NullPointerWithZeroSizeIsAllowed) {
  Sha256 hasher;
  hasher.Update(nullptr, 0);
  EXPECT_EQ(Sha256DigestHex(hasher.Finish()), Sha256Hex(""));
}

TEST(Sha256, DigestBytesAreBigEndianWords) {
  Sha256 hasher;
  hasher.Update("abc");
  const Sha256Digest digest = hasher.Finish();
  EXPECT_EQ(digest[0], 0xba);
  EXPECT_EQ(digest[1], 0x78);
  EXPECT_EQ(digest[31], 0xad);
}

// A long pseudo-random message fed in pieces, and a copy taken half way
// that continues on its own; reference digest from Python's hashlib.
TEST(Sha256, LongMessageInPiecesAndCopies) {
  std::string message;
  uint32_t state = 12345;
  for (int i = 0; i < 5000; ++i) {
    state = state * 1664525u + 1013904223u;
    message.push_back(static_cast<char>(state >> 24));
  }
  const std::string expected =
      "79242cf0e12e4514692dbf9426708cf5940e2a93fab55f1869bd86aa3cf1b38c";
  EXPECT_EQ(Sha256Hex(message), expected);
  Sha256 hasher;
  for (size_t offset = 0; offset < 2331; offset += 777) {
    hasher.Update(std::string_view(message).substr(offset, 777));
  }
  Sha256 copy = hasher;
  hasher.Update(std::string_view(message).substr(2331));
  EXPECT_EQ(Sha256DigestHex(hasher.Finish()), expected);
  copy.Update(std::string_view(message).substr(2331));
  const Sha256 moved = std::move(copy);
  Sha256 finished = moved;
  EXPECT_EQ(Sha256DigestHex(finished.Finish()), expected);
}

}  // namespace
}  // namespace panconvert
