#include "formats/pickle.h"

#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <cstring>
#include <string>

namespace panconvert {
namespace {

using testing::FromHex;

using testing::ExpectFileError;
using Kind = PickleValue::Kind;

// pickle.dumps(d, protocol=P) with Python 3.11 and numpy 1.24.2 of
//   d = {'a': np.arange(6, dtype='<f4').reshape(2, 3),
//        'b': np.array(['x', None], dtype=object),
//        'c': [(np.array([1, 2]), np.float64(0.5), 3, -70000, 2**40, True,
//               None, 1.25, b'\x00', 'é')]}
// (protocol 3: GLOBAL; 4: STACK_GLOBAL, FRAME, MEMOIZE; 5: the same here).
constexpr const char* kp3Hex =
    "80037d7100285801000000617101636e756d70792e636f72652e6d756c74696172726179"
    "0a5f7265636f6e7374727563740a7102636e756d70790a6e6461727261790a71034b0085"
    "71044301627105877106527107284b014b024b03867108636e756d70790a64747970650a"
    "710958020000006634710a898887710b52710c284b0358010000003c710d4e4e4e4affff"
    "ffff4affffffff4b0074710e62894318000000000000803f000000400000404000008040"
    "0000a040710f747110625801000000627111680268034b00857112680587711352711428"
    "4b014b02857115680958020000004f3871168988877117527118284b0358010000007c71"
    "194e4e4e4affffffff4affffffff4b3f74711a62895d711b28580100000078711c4e6574"
    "711d62580100000063711e5d711f28680268034b008571206805877121527122284b014b"
    "0285712368095802000000693871248988877125527126284b03680d4e4e4e4affffffff"
    "4affffffff4b007471276289431001000000000000000200000000000000712874712962"
    "636e756d70792e636f72652e6d756c746961727261790a7363616c61720a712a68095802"
    "0000006638712b898887712c52712d284b03680d4e4e4e4affffffff4affffffff4b0074"
    "712e624308000000000000e03f712f8671305271314b034a90eefeff8a06000000000001"
    "884e473ff400000000000043010071325802000000c3a9713374713461752e";
constexpr const char* kp4Hex =
    "800495b3010000000000007d94288c0161948c156e756d70792e636f72652e6d756c7469"
    "6172726179948c0c5f7265636f6e7374727563749493948c056e756d7079948c076e6461"
    "727261799493944b0085944301629487945294284b014b024b03869468058c0564747970"
    "659493948c02663494898887945294284b038c013c944e4e4e4affffffff4affffffff4b"
    "00749462894318000000000000803f0000004000004040000080400000a040947494628c"
    "016294680468074b008594680987945294284b014b028594680e8c024f38948988879452"
    "94284b038c017c944e4e4e4affffffff4affffffff4b3f749462895d94288c0178944e65"
    "7494628c0163945d9428680468074b008594680987945294284b014b028594680e8c0269"
    "3894898887945294284b0368124e4e4e4affffffff4affffffff4b007494628943100100"
    "00000000000002000000000000009474946268028c067363616c6172949394680e8c0266"
    "3894898887945294284b0368124e4e4e4affffffff4affffffff4b007494624308000000"
    "000000e03f94869452944b034a90eefeff8a06000000000001884e473ff4000000000000"
    "430100948c02c3a994749461752e";
constexpr const char* kp5Hex =
    "800595ce010000000000007d94288c0161948c126e756d70792e636f72652e6e756d6572"
    "6963948c0b5f66726f6d6275666665729493942896180000000000000000000000000080"
    "3f0000004000004040000080400000a040948c056e756d7079948c056474797065949394"
    "8c02663494898887945294284b038c013c944e4e4e4affffffff4affffffff4b00749462"
    "4b024b0386948c014394749452948c0162948c156e756d70792e636f72652e6d756c7469"
    "6172726179948c0c5f7265636f6e73747275637494939468068c076e6461727261799493"
    "944b0085944301629487945294284b014b02859468088c024f3894898887945294284b03"
    "8c017c944e4e4e4affffffff4affffffff4b3f749462895d94288c0178944e657494628c"
    "0163945d9428680428961000000000000000010000000000000002000000000000009468"
    "088c02693894898887945294284b03680c4e4e4e4affffffff4affffffff4b007494624b"
    "028594680f7494529468138c067363616c617294939468088c0266389489888794529428"
    "4b03680c4e4e4e4affffffff4affffffff4b007494624308000000000000e03f94869452"
    "944b034a90eefeff8a06000000000001884e473ff4000000000000430100948c02c3a994"
    "749461752e";
constexpr const char* kbeHex =
    "80049596000000000000008c156e756d70792e636f72652e6d756c74696172726179948c"
    "0c5f7265636f6e7374727563749493948c056e756d7079948c076e646172726179949394"
    "4b0085944301629487945294284b014b024b03869468038c0564747970659493948c0269"
    "3294898887945294284b038c013e944e4e4e4affffffff4affffffff4b0074946288430c"
    "000000030001000400020005947494622e";
constexpr const char* kp2Hex =
    "8002636e756d70792e636f72652e6d756c746961727261790a5f7265636f6e7374727563"
    "740a7100636e756d70790a6e6461727261790a71014b00857102635f636f646563730a65"
    "6e636f64650a7103580100000062710458060000006c6174696e31710586710652710787"
    "7108527109284b014b0385710a636e756d70790a64747970650a710b5802000000753271"
    "0c898887710d52710e284b0358010000003c710f4e4e4e4affffffff4affffffff4b0074"
    "711062896803580600000000000100020071116805867112527113747114622e";

void ExpectSampleDict(const PickleValue& d) {
  ASSERT_EQ(d.kind, Kind::kDict);
  ASSERT_EQ(d.items.size(), 6u);
  const PickleValue* a = d.Find("a");
  ASSERT_NE(a, nullptr);
  ASSERT_EQ(a->kind, Kind::kArray);
  EXPECT_EQ(a->array.dtype, DType::kFloat32);
  EXPECT_EQ(a->array.shape, (std::vector<int64_t>{2, 3}));
  for (int i = 0; i < 6; ++i) EXPECT_EQ(a->array.GetAsDouble(i), i);
  const PickleValue* b = d.Find("b");
  ASSERT_NE(b, nullptr);
  ASSERT_EQ(b->kind, Kind::kObjectArray);
  EXPECT_EQ(b->array.shape, (std::vector<int64_t>{2}));
  ASSERT_EQ(b->Size(), 2u);
  EXPECT_EQ(b->items[0].kind, Kind::kStr);
  EXPECT_EQ(b->items[0].text, "x");
  EXPECT_TRUE(b->items[1].IsNone());
  const PickleValue* c = d.Find("c");
  ASSERT_NE(c, nullptr);
  ASSERT_EQ(c->kind, Kind::kList);
  ASSERT_EQ(c->Size(), 1u);
  const PickleValue& t = c->items[0];
  ASSERT_EQ(t.kind, Kind::kTuple);
  ASSERT_EQ(t.Size(), 10u);
  EXPECT_EQ(t.items[0].array.dtype, DType::kInt64);
  EXPECT_EQ(t.items[0].array.GetAsDouble(1), 2.0);
  EXPECT_EQ(t.items[1].kind, Kind::kFloat);  // numpy.float64 scalar
  EXPECT_EQ(t.items[1].number, 0.5);
  EXPECT_EQ(t.items[2].integer, 3);
  EXPECT_EQ(t.items[3].integer, -70000);
  EXPECT_EQ(t.items[4].integer, int64_t{1} << 40);
  EXPECT_EQ(t.items[5].kind, Kind::kBool);
  EXPECT_TRUE(t.items[5].boolean);
  EXPECT_TRUE(t.items[6].IsNone());
  EXPECT_EQ(t.items[7].number, 1.25);
  EXPECT_EQ(t.items[8].kind, Kind::kBytes);
  EXPECT_EQ(t.items[8].text, std::string(1, '\0'));
  EXPECT_EQ(t.items[9].text, "\xc3\xa9");
}

TEST(PickleTest, ReadsNumpyPicklesOfProtocols3To5) {
  ExpectSampleDict(ReadPickle(FromHex(kp3Hex), "p3.pkl"));
  ExpectSampleDict(ReadPickle(FromHex(kp4Hex), "p4.pkl"));
  ExpectSampleDict(ReadPickle(FromHex(kp5Hex), "p5.pkl"));
}

TEST(PickleTest, BigEndianFortranArrayBecomesLittleEndianCOrder) {
  // np.asfortranarray(np.arange(6, dtype='>i2').reshape(2, 3)), protocol 4.
  const PickleValue v = ReadPickle(FromHex(kbeHex), "be.pkl");
  ASSERT_EQ(v.kind, Kind::kArray);
  EXPECT_EQ(v.array.dtype, DType::kInt16);
  EXPECT_EQ(v.array.shape, (std::vector<int64_t>{2, 3}));
  for (int i = 0; i < 6; ++i) EXPECT_EQ(v.array.GetAsDouble(i), i);
}

TEST(PickleTest, RefusesOtherGlobals) {
  // Protocol 2 pickles bytes through _codecs.encode: a global we refuse.
  ExpectFileError([] { ReadPickle(FromHex(kp2Hex), "p2.pkl"); },
                  "p2.pkl",
                  "pickle byte 62: opcode 0x63 GLOBAL: global _codecs.encode "
                  "is not accepted");
  // pickle.dumps of os.system (protocol 4): the classic exploit.
  const std::string exploit =
      std::string("\x80\x04\x8c\x05posix") + "\x94\x8c\x06system\x94\x93\x94.";
  ExpectFileError(
      [&] { ReadPickle(AsBytes(exploit), "x.pkl"); },
      "x.pkl",
      "opcode 0x93 STACK_GLOBAL: global posix.system is not accepted");
}

TEST(PickleTest, RefusesOpcodesOutsideTheSubset) {
  const auto refuse = [](const std::string& bytes, const std::string& what) {
    ExpectFileError(
        [&] { ReadPickle(AsBytes(bytes), "y.pkl"); }, "y.pkl", what);
  };
  refuse(std::string("\x80\x04K\x01Q.", 6), "opcode 0x51 BINPERSID");
  refuse(std::string("\x80\x04\x82\x01.", 5), "opcode 0x82 EXT1");
  refuse(std::string("\x80\x04\x8f.", 4), "opcode 0x8f EMPTY_SET");
  refuse(std::string("\x80\x04\x97.", 4), "opcode 0x97 NEXT_BUFFER");
  refuse("I1\n.", "opcode 0x49 INT");  // protocol 0 text
  refuse(std::string("\x80\x01N.", 4), "protocol 1 (expected 2 to 5)");
  // REDUCE of a non-callable, BUILD on a list.
  refuse(std::string("\x80\x04N)R.", 5), "REDUCE of something not callable");
  refuse(std::string("\x80\x04]Nb.", 5), "BUILD on something that is not");
}

TEST(PickleTest, ChecksDeclaredSizesBeforeAllocating) {
  // BINBYTES8 declaring 2^62 bytes in a 20-byte input.
  std::string huge("\x80\x04\x8e", 3);
  huge += std::string("\x00\x00\x00\x00\x00\x00\x00\x40", 8) + "abc.";
  ExpectFileError([&] { ReadPickle(AsBytes(huge), "z.pkl"); },
                  "z.pkl",
                  "truncated: bytes needs 4611686018427387904");
  ExpectFileError(
      [] { ReadPickle(AsBytes(std::string("\x80\x04K", 3)), "t.pkl"); },
      "t.pkl",
      "truncated");
  ExpectFileError(
      [] { ReadPickle(AsBytes(std::string("\x80\x04NN.", 5)), "s.pkl"); },
      "s.pkl",
      "STOP with 2 values on the stack");
  ExpectFileError(
      [] { ReadPickle(AsBytes(std::string("\x80\x04N.N", 5)), "e.pkl"); },
      "e.pkl",
      "1 bytes after STOP");
}

TEST(PickleTest, BoundsNestingCyclesAndReuse) {
  // 100 nested empty lists in one: [[[...]]].
  std::string deep("\x80\x04", 2);
  for (int i = 0; i < 100; ++i) deep += "]";
  for (int i = 0; i < 99; ++i) deep += "a";
  deep += ".";
  ExpectFileError([&] { ReadPickle(AsBytes(deep), "d.pkl"); },
                  "d.pkl",
                  "nesting deeper than 64");
  // l = []; l.append(l).
  ExpectFileError(
      [] {
        ReadPickle(AsBytes(std::string("\x80\x04]\x94h\x00"
                                       "a.",
                                       7)),
                   "c.pkl");
      },
      "c.pkl",
      "an object placed into itself");
  // A list appended to after it went into a tuple.
  ExpectFileError(
      [] {
        ReadPickle(AsBytes(std::string("\x80\x04]\x94\x85h\x00"
                                       "Na.",
                                       10)),
                   "m.pkl");
      },
      "m.pkl",
      "already inside another");
  // A 1000-byte bytes object referenced 40 times by the memo: 40 kB from ~1 kB.
  std::string reuse("\x80\x04", 2);
  reuse.append("B\xe8\x03\x00\x00", 5);
  reuse.append(1000, 'x');
  reuse +=
      "\x94"
      "0(";  // memoize, pop, mark
  for (int i = 0; i < 40; ++i) reuse += std::string("h\x00", 2);
  reuse += "t\x94.";
  ExpectFileError([&] { ReadPickle(AsBytes(reuse), "r.pkl"); },
                  "r.pkl",
                  "more than 4x the pickle's size");
}

TEST(PickleTest, RealMegaDepthSceneInfo) {
  PANCONVERT_REAL_SAMPLE(path, "megadepth/scene_info/0015_0.1_0.3.npz");
  // Facts from /usr/bin/python3 (numpy 1.24.2): pickle.load of the file is a
  // dict of image_paths, depth_paths, intrinsics, poses (object arrays of
  // 2429 entries, 445 not None) and pair_infos (list of 300 tuples
  // (int64 array [i, j], numpy.float64 overlap, float64 array of 4)).
  // image_paths[0] = 'Undistorted_SfM/0015/images/549917433_99b38abc41_o.jpg',
  // image_paths[1] is None; intrinsics[0] = [[1750.01, 0, 800], [0, 1749.62,
  // 599.5], [0, 0, 1]]; poses[0][0, 3] = -5.95526, poses[0][2, 2] =
  // -0.7383872347772068; pair_infos[0] = ([580, 1398], 0.23257960313797876,
  // [873.151, 502.523, 824.958, 573.615]); pair_infos[299][1] =
  // 0.19212843086483689.
  const PickleValue d = ReadPickle(path);
  ASSERT_EQ(d.kind, Kind::kDict);
  const PickleValue* images = d.Find("image_paths");
  const PickleValue* depths = d.Find("depth_paths");
  const PickleValue* intrinsics = d.Find("intrinsics");
  const PickleValue* poses = d.Find("poses");
  const PickleValue* pairs = d.Find("pair_infos");
  ASSERT_TRUE(images && depths && intrinsics && poses && pairs);
  EXPECT_EQ(images->kind, Kind::kObjectArray);
  EXPECT_EQ(images->Size(), 2429u);
  int not_none = 0;
  for (const PickleValue& p : images->items) not_none += !p.IsNone();
  EXPECT_EQ(not_none, 445);
  EXPECT_EQ(images->items[0].text,
            "Undistorted_SfM/0015/images/549917433_99b38abc41_o.jpg");
  EXPECT_TRUE(images->items[1].IsNone());
  EXPECT_EQ(depths->items[0].text,
            "phoenix/S6/zl548/MegaDepth_v1/0015/dense0/depths/"
            "549917433_99b38abc41_o.h5");
  const Array& k = intrinsics->items[0].array;
  EXPECT_EQ(k.dtype, DType::kFloat64);
  EXPECT_EQ(k.shape, (std::vector<int64_t>{3, 3}));
  EXPECT_EQ(k.GetAsDouble(0), 1750.01);
  EXPECT_EQ(k.GetAsDouble(4), 1749.62);
  EXPECT_EQ(k.GetAsDouble(2), 800.0);
  EXPECT_EQ(k.GetAsDouble(5), 599.5);
  const Array& pose = poses->items[0].array;
  EXPECT_EQ(pose.shape, (std::vector<int64_t>{4, 4}));
  EXPECT_EQ(pose.GetAsDouble(3), -5.95526);
  EXPECT_EQ(pose.GetAsDouble(10), -0.7383872347772068);
  ASSERT_EQ(pairs->kind, Kind::kList);
  ASSERT_EQ(pairs->Size(), 300u);
  const PickleValue& first = pairs->items[0];
  ASSERT_EQ(first.Size(), 3u);
  EXPECT_EQ(first.items[0].array.dtype, DType::kInt64);
  EXPECT_EQ(first.items[0].array.GetAsDouble(0), 580);
  EXPECT_EQ(first.items[0].array.GetAsDouble(1), 1398);
  EXPECT_EQ(first.items[1].number, 0.23257960313797876);
  EXPECT_EQ(first.items[2].array.GetAsDouble(3), 573.615);
  EXPECT_EQ(pairs->items[299].items[1].number, 0.19212843086483689);
}

}  // namespace
}  // namespace panconvert
