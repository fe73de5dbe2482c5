#pragma once

// A sample as stored in a shard (DESIGN.md §3) and its tar members.
//
// Members of one sample, always in this order:
//   KEY.img0.<jpg|png|ppm>  the reference image's bytes as given (never
//                           re-encoded; ppm: 8-bit binary P6)
//   KEY.img1.<jpg|png|ppm>  the target image's bytes
//   KEY.flow.npy        float32 (H, W, 2), C order, little-endian, npy v1.0
//                       (codec npy, the default, lossless), or
//   KEY.flow.png        KITTI 16-bit PNG: R = round(64 u + 32768),
//                       G = round(64 v + 32768), B = 1 valid / 0 invalid;
//                       components beyond +-511 px become invalid; 1/64 px
//                       steps (codec kitti16, lossy)
//   KEY.valid.png       8-bit gray, 255 valid / 0 invalid (npy codec only)
//   KEY.json            metadata, compact, keys sorted
// Keys: [a-z0-9_] only, 1..90 characters. See docs/shards.md.

#include "core/types.h"
#include "formats/binary_io.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <map>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace panconvert {

inline constexpr size_t kMaxSampleKeyLength = 90;

// The sample cannot be stored as given (bad key, images that do not match the
// flow's size, NaN flow, ...). A data error: the pipeline records it in
// rejects.jsonl.
class SampleError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class FlowCodec {
  kNpy,      // KEY.flow.npy + KEY.valid.png, lossless
  kKitti16,  // KEY.flow.png, 1/64 px, +-511 px
};

// "npy" / "kitti16".
std::string_view FlowCodecName(FlowCodec codec);
// Parses "npy" / "kitti16"; throws std::invalid_argument otherwise.
FlowCodec ParseFlowCodec(std::string_view name);

struct Sample {
  std::string key;
  Bytes image0;  // encoded image bytes (PNG, JPEG or 8-bit binary PPM)
  Bytes image1;
  std::string image0_ext = "png";  // "png", "jpg" or "ppm"; match the bytes
  std::string image1_ext = "png";
  FlowField flow;  // img0's size; CV_32FC2 + CV_8UC1 (255/0)
  nlohmann::json meta = nlohmann::json::object();  // KEY.json
};

// One tar member: its full name ("KEY.img0.png") and bytes. The bytes are
// `data` followed by the pixels of `tail` when it is not empty: the flow
// field behind its .npy header, shared instead of copied (a 1024x768 field
// is 6.3 MB per sample; the copy and its fresh pages were ~6 % of a posed
// conversion's CPU time, docs/benchmarks.md).
struct ShardMember {
  std::string name;
  Bytes data;
  cv::Mat tail = cv::Mat();  // empty, or continuous

  ByteSpan tail_bytes() const {
    return tail.empty() ? ByteSpan()
                        : ByteSpan(tail.data, tail.total() * tail.elemSize());
  }
  uint64_t size() const { return data.size() + tail_bytes().size(); }
  // data + tail as one buffer (tests, small writers).
  Bytes Contents() const;
};

// True when `key` has 1..90 characters, all in [a-z0-9_].
bool IsValidSampleKey(std::string_view key);

// Builds a valid key from arbitrary text: lowercases, maps every character
// outside [a-z0-9_] to '_' and, when the result is longer than 90
// characters, keeps the first 73 and appends '_' and the first 16 hex digits
// of SHA-256 of the original text (deterministic and collision-resistant).
std::string MakeSampleKey(std::string_view text);

// The extensions of the image members, KEY.img0.EXT and KEY.img1.EXT.
inline constexpr const char* kImageMemberExtensions[] = {"png", "jpg", "ppm"};

// "png" / "jpg" / "ppm" from the image bytes' signature (a PPM must pass
// CheckStorablePpm of formats/image.h); throws SampleError for anything else.
std::string ImageExtension(ByteSpan bytes, const std::string& what);

// The checks EncodeSampleMembers makes before encoding: the key, meta a JSON
// object whose "key" (when present) is the key, image extensions against
// their bytes and img0's size against the flow, flow type, finite values,
// mask 0/255, (0, 0) at invalid pixels. Throws SampleError. What a sample
// read without writing it (the Python module) must pass to be the sample a
// shard would hold.
void CheckSampleForShard(const Sample& sample);

// CheckSampleForShard, then encodes its members in the fixed order. Throws
// SampleError.
std::vector<ShardMember> EncodeSampleMembers(const Sample& sample,
                                             FlowCodec codec);
// The same, moving the image bytes into the members and sharing the flow
// field (ShardMember::tail) instead of copying them.
std::vector<ShardMember> EncodeSampleMembers(Sample&& sample, FlowCodec codec);

// Member names of a sample in the order EncodeSampleMembers writes them.
std::vector<std::string> SampleMemberNames(const Sample& sample,
                                           FlowCodec codec);

// Splits "KEY.rest" into key and "rest" (the extension after the first dot).
// Returns false when the name has no dot.
bool SplitMemberName(std::string_view name, std::string* key, std::string* ext);

// The inverse of EncodeSampleMembers: `members` maps an extension ("img0.png",
// "flow.npy", "json", ...) to its bytes. Throws FileError naming `shard` and
// the key when a member is missing, duplicated or undecodable.
Sample DecodeSampleMembers(const std::string& key,
                           const std::map<std::string, Bytes>& members,
                           const std::filesystem::path& shard);

// The codec a decoded sample's members used (from the flow member's name).
FlowCodec DetectFlowCodec(const std::map<std::string, Bytes>& members);

}  // namespace panconvert
