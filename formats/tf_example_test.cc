#include "formats/tf_example.h"

#include "formats/test_util.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace panconvert {
namespace {

using testing::ExpectFileError;

Bytes B(std::initializer_list<int> values) {
  Bytes out;
  for (const int v : values) out.push_back(static_cast<uint8_t>(v));
  return out;
}

// Example{features{feature{"a": int64_list{1, 300}}}} as protobuf encodes
// it, written out by hand (packed: 0a 03 01 ac 02).
Bytes HandEncoded(const Bytes& int64_list, int kind_tag = 0x1a) {
  Bytes feature = B({kind_tag, static_cast<int>(int64_list.size())});
  feature.insert(feature.end(), int64_list.begin(), int64_list.end());
  Bytes entry = B({0x0a, 0x01, 'a', 0x12, static_cast<int>(feature.size())});
  entry.insert(entry.end(), feature.begin(), feature.end());
  Bytes features = B({0x0a, static_cast<int>(entry.size())});
  features.insert(features.end(), entry.begin(), entry.end());
  Bytes example = B({0x0a, static_cast<int>(features.size())});
  example.insert(example.end(), features.begin(), features.end());
  return example;
}

TEST(TfExample, DecodesPackedAndUnpackedInt64) {
  for (const Bytes& list :
       {B({0x0a, 0x03, 0x01, 0xac, 0x02}), B({0x08, 0x01, 0x08, 0xac, 0x02})}) {
    const Bytes record = HandEncoded(list);
    const TfExample example = DecodeTfExample(record, "r");
    ASSERT_EQ(example.size(), 1u);
    const TfFeature& a = example.at("a");
    EXPECT_EQ(a.kind, TfFeatureKind::kInt64);
    EXPECT_EQ(a.count, 2u);
    EXPECT_EQ(Int64Values(a, 0, 2, "r", "a"), (std::vector<int64_t>{1, 300}));
    EXPECT_EQ(Int64Values(a, 1, 1, "r", "a"), (std::vector<int64_t>{300}));
  }
}

TEST(TfExample, WriterRoundTrip) {
  TfExampleWriter writer;
  writer.bytes["video"] = {Bytes{1, 2, 3}, Bytes{}};
  writer.floats["metadata/forward_flow_range"] = {-1.5f, 2.25f};
  writer.int64s["flow"] = {0, 65535, -1, int64_t{1} << 40};
  const Bytes record = writer.Encode();
  const TfExample example = DecodeTfExample(record, "r");
  ASSERT_EQ(example.size(), 3u);
  EXPECT_EQ(example.at("video").bytes.size(), 2u);
  EXPECT_EQ(example.at("video").bytes[0].size(), 3u);
  EXPECT_EQ(FloatValues(example.at("metadata/forward_flow_range"), "r", "m"),
            (std::vector<float>{-1.5f, 2.25f}));
  EXPECT_EQ(Int64Values(example.at("flow"), 0, 4, "r", "flow"),
            (std::vector<int64_t>{0, 65535, -1, int64_t{1} << 40}));
  ExpectFileError([&] { FloatValues(example.at("flow"), "r", "flow"); },
                  "r",
                  "feature \"flow\" is a int64_list, expected float_list");
  ExpectFileError([&] { Int64Values(example.at("flow"), 3, 2, "r", "flow"); },
                  "r",
                  "holds 4 values, not [3, 5)");
}

// The sparse index finds each Feature message without reading the values,
// and a Feature decoded from its range equals the one of the full decode.
TEST(TfExample, SparseIndexMatchesFullDecode) {
  TfExampleWriter writer;
  writer.bytes["metadata/video_name"] = {Bytes{'v', '7'}};
  writer.bytes["video"] = {Bytes(5000, 0xab), Bytes(300, 1)};
  writer.int64s["forward_flow"] = std::vector<int64_t>(10000, 65535);
  const Bytes record = writer.Encode();
  size_t reads = 0, bytes_read = 0;
  const TfReadFn read = [&](uint64_t offset, uint8_t* out, size_t n) {
    ASSERT_LE(offset + n, record.size());
    std::copy_n(record.begin() + static_cast<ptrdiff_t>(offset), n, out);
    ++reads;
    bytes_read += n;
  };
  const auto ranges = IndexTfExampleFeatures(record.size(), read, "r");
  ASSERT_EQ(ranges.size(), 3u);
  EXPECT_LT(bytes_read, 400u);  // of a record of ~35 KB
  const TfExample full = DecodeTfExample(record, "r");
  for (const auto& [key, range] : ranges) {
    const TfFeature one = DecodeTfFeature(
        ByteSpan(record.data() + range.offset, range.length), "r", key);
    EXPECT_EQ(one.kind, full.at(key).kind) << key;
    EXPECT_EQ(one.count, full.at(key).count) << key;
  }
  // A truncated record fails the same way as the full decode.
  EXPECT_THROW(IndexTfExampleFeatures(record.size() - 3, read, "r"), FileError);
}

TEST(TfExample, RefusesMalformedMessages) {
  const Bytes good = HandEncoded(B({0x0a, 0x03, 0x01, 0xac, 0x02}));
  // Every truncation is a FileError, never a crash.
  for (size_t n = 1; n < good.size(); ++n) {
    EXPECT_THROW(DecodeTfExample(ByteSpan(good.data(), n), "r"), FileError)
        << n;
  }
  // A length that runs past the message.
  Bytes long_length = good;
  long_length[1] = 0x7f;
  ExpectFileError(
      [&] { DecodeTfExample(long_length, "rec 7"); }, "rec 7", "runs past the");
  // A group (wire type 3).
  ExpectFileError([&] { DecodeTfExample(B({0x0b}), "r"); }, "r", "wire type 3");
  // A varint of 11 bytes.
  Bytes varint = B({0x10});  // field 2 (unknown, skipped) as a varint
  for (int i = 0; i < 10; ++i) varint.push_back(0xff);
  varint.push_back(0x01);
  ExpectFileError([&] { DecodeTfExample(varint, "r"); }, "r", "varint");
  // Two kinds in one Feature.
  // An int64_list and then a float_list in one Feature.
  const Bytes feature = B({0x1a, 0x03, 0x0a, 0x01, 0x01, 0x12, 0x00});
  Bytes entry = B({0x0a, 0x01, 'a', 0x12, static_cast<int>(feature.size())});
  entry.insert(entry.end(), feature.begin(), feature.end());
  Bytes features = B({0x0a, static_cast<int>(entry.size())});
  features.insert(features.end(), entry.begin(), entry.end());
  Bytes two = B({0x0a, static_cast<int>(features.size())});
  two.insert(two.end(), features.begin(), features.end());
  ExpectFileError(
      [&] { DecodeTfExample(two, "r"); }, "r", "more than one of bytes_list");
  // The same feature name twice.
  Bytes twice = good;
  twice.insert(twice.end(), good.begin(), good.end());
  ExpectFileError([&] { DecodeTfExample(twice, "r"); }, "r", "appears twice");
  // A packed int64 run ending inside a varint.
  ExpectFileError(
      [&] {
        DecodeTfExample(HandEncoded(B({0x0a, 0x01, 0x81})), "r");
      },
      "r",
      "ends inside a varint");
  // Packed floats not a multiple of 4 bytes.
  const Bytes bad_float = HandEncoded(B({0x0a, 0x03, 0, 0, 0}), 0x12);
  ExpectFileError([&] { DecodeTfExample(bad_float, "r"); },
                  "r",
                  "not a multiple of 4 bytes");
}

}  // namespace
}  // namespace panconvert
