#include "formats/npz.h"

#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <string>

namespace panconvert {
namespace {

using testing::FromHex;

using testing::ExpectFileError;
using Kind = PickleValue::Kind;

// np.savez (s) and np.savez_compressed (c) with numpy 1.24.2 of
//   p=np.array(['a/b.jpg', None], dtype=object), m=np.arange(4, dtype='<i4')
// (zipfile writes a zip64 extra field in each local header).
constexpr const char* ksNpzHex =
    "504b0304140000000000000021008a47c266290100002901000005001400702e6e707901"
    "00100029010000000000002901000000000000934e554d5059010076007b276465736372"
    "273a20277c4f272c2027666f727472616e5f6f72646572273a2046616c73652c20277368"
    "617065273a2028322c292c207d2020202020202020202020202020202020202020202020"
    "202020202020202020202020202020202020202020202020202020202020202020202020"
    "20200a8003636e756d70792e636f72652e6d756c746961727261790a5f7265636f6e7374"
    "727563740a7100636e756d70790a6e6461727261790a71014b0085710243016271038771"
    "04527105284b014b02857106636e756d70790a64747970650a710758020000004f387108"
    "898887710952710a284b0358010000007c710b4e4e4e4affffffff4affffffff4b3f7471"
    "0c62895d710d285807000000612f622e6a7067710e4e6574710f622e504b030414000000"
    "000000002100fe741ed49000000090000000050014006d2e6e7079010010009000000000"
    "0000009000000000000000934e554d5059010076007b276465736372273a20273c693427"
    "2c2027666f727472616e5f6f72646572273a2046616c73652c20277368617065273a2028"
    "342c292c207d202020202020202020202020202020202020202020202020202020202020"
    "2020202020202020202020202020202020202020202020202020202020200a0000000001"
    "0000000200000003000000504b01021403140000000000000021008a47c2662901000029"
    "010000050000000000000000000000800100000000702e6e7079504b0102140314000000"
    "000000002100fe741ed49000000090000000050000000000000000000000800160010000"
    "6d2e6e7079504b0506000000000200020066000000270200000000";
constexpr const char* kcNpzHex =
    "504b0304140000000800000021008a47c266d80000002901000005001400702e6e707901"
    "0010002901000000000000d8000000000000009bec17ea1b10c9c850c650ad9e925a9c5c"
    "a46ea5a05ee3afaea3a09e965f54529498179f5f94920a12764bcc294e058a17672416a4"
    "02f91a463a9a3a0ab50a9400ae06e6e4bcd2dc824abde4fca254bddcd29c92ccc4a2a2c4"
    "4aaef8a2d4e4fcbce292a2d2e412ae4206882aaebc14886c21a337436b21933363522173"
    "7b214b5021ab8637a337536b211b54614a4965412a57217b0413030383bf45214767477b"
    "2167502197863773042350aca690dbcfcfcfeb3f1080096ffb92429ea4ced8425e8d0876"
    "a07ca27e925e56417a219f5f6a49217f921e00504b030414000000080000002100fe741e"
    "d44e00000090000000050014006d2e6e70790100100090000000000000004e0000000000"
    "00009bec17ea1b10c9c850c650ad9e925a9c5ca46ea5a06e9369a2aea3a09e965f545294"
    "98179f5f94920a12774bcc294e058a17672416a402f91a263a9a3a0ab50a14002e062060"
    "0462262066066200504b01021403140000000800000021008a47c266d800000029010000"
    "050000000000000000000000800100000000702e6e7079504b0102140314000000080000"
    "002100fe741ed44e0000009000000005000000000000000000000080010f0100006d2e6e"
    "7079504b0506000000000200020066000000940100000000";

void ExpectSample(const PickleValue& d) {
  ASSERT_EQ(d.kind, Kind::kDict);
  const PickleValue* p = d.Find("p");
  const PickleValue* m = d.Find("m");
  ASSERT_TRUE(p && m);
  ASSERT_EQ(p->kind, Kind::kObjectArray);
  ASSERT_EQ(p->Size(), 2u);
  EXPECT_EQ(p->items[0].text, "a/b.jpg");
  EXPECT_TRUE(p->items[1].IsNone());
  ASSERT_EQ(m->kind, Kind::kArray);
  EXPECT_EQ(m->array.dtype, DType::kInt32);
  EXPECT_EQ(m->array.GetAsDouble(3), 3.0);
}

TEST(NpzTest, ReadsNumpySavezStoredAndCompressed) {
  const Bytes stored = FromHex(ksNpzHex);
  const Bytes compressed = FromHex(kcNpzHex);
  EXPECT_TRUE(LooksLikeZip(stored));
  ExpectSample(ReadNpz(stored, "s.npz"));
  ExpectSample(ReadNpz(compressed, "c.npz"));
}

TEST(NpzTest, EncodeRoundTrips) {
  const Bytes original = FromHex(ksNpzHex);
  const PickleValue d = ReadNpz(original, "s.npz");
  std::vector<std::pair<std::string, PickleValue>> members;
  for (size_t k = 0; k < d.items.size(); k += 2) {
    members.emplace_back(d.items[k].text, d.items[k + 1]);
  }
  ExpectSample(ReadNpz(EncodeNpz(members), "ours.npz"));
}

TEST(NpzTest, RefusesCorruptArchives) {
  const Bytes original = FromHex(ksNpzHex);
  Bytes flipped = original;
  flipped[200] ^= 0x01;  // inside the first member's data
  ExpectFileError([&] { ReadNpz(flipped, "f.npz"); }, "f.npz", "CRC-32");
  const Bytes cut(original.begin(), original.end() - 30);
  ExpectFileError([&] { ReadNpz(cut, "t.npz"); }, "t.npz", "zip");
  // Both members named p.npy.
  PickleValue m;
  m.kind = Kind::kArray;
  m.array.dtype = DType::kUInt8;
  m.array.shape = {1};
  m.array.data = {7};
  ExpectFileError(
      [&] {
        ReadNpz(EncodeNpz({{"p", m}, {"p", m}}), "d.npz");
      },
      "d.npz",
      "member p.npy: duplicate name");
}

}  // namespace
}  // namespace panconvert
