// libFuzzer harness: checked image decoding (PNG / JPEG / PNM / WebP), and a
// differential check of the direct PNG decoder: wherever it takes a file,
// cv::imdecode must decode that file to the same Mat (formats/png_decode.h).
// For that check the chunk CRCs of the input are recomputed first, so that
// mutations reach the decoder instead of stopping at CheckImage's CRC test.
#include "formats/fuzz/fuzz_util.h"
#include "formats/image.h"
#include "formats/png_decode.h"

#include <opencv2/imgcodecs.hpp>

#include <vector>
#include <zlib.h>

namespace {

// Rewrites every complete chunk's CRC in place (PNG signature assumed).
void RepairPngCrcs(std::vector<uint8_t>& png) {
  size_t at = 8;
  while (at + 12 <= png.size()) {
    const uint32_t length = panconvert::LoadU32BE(png.data() + at);
    if (length > png.size() - at - 12) return;
    const uint32_t crc = static_cast<uint32_t>(
        crc32(0, png.data() + at + 4, static_cast<uInt>(length) + 4));
    const size_t crc_at = at + 8 + length;
    for (int i = 0; i < 4; ++i) {
      png[crc_at + i] = static_cast<uint8_t>(crc >> (24 - 8 * i));
    }
    at = crc_at + 4;
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  PANCONVERT_FUZZ_TRY((void)DecodeImage(fuzz::AsSpan(data, size), "fuzz.img"));

  std::vector<uint8_t> png(data, data + size);
  RepairPngCrcs(png);
  const ByteSpan bytes(png.data(), png.size());
  bool is_png = false;
  PANCONVERT_FUZZ_TRY(is_png = CheckImage(bytes, "fuzz.png").codec ==
                               ImageCodec::kPng);
  if (!is_png) return 0;
  for (const int flags : {int{cv::IMREAD_UNCHANGED},
                          int{cv::IMREAD_COLOR},
                          int{cv::IMREAD_GRAYSCALE}}) {
    const std::optional<cv::Mat> direct = DecodePngDirect(bytes, flags);
    if (!direct) continue;
    const cv::Mat buffer(1, static_cast<int>(png.size()), CV_8UC1, png.data());
    const cv::Mat reference = cv::imdecode(buffer, flags);
    if (reference.empty() || reference.type() != direct->type() ||
        reference.size() != direct->size() ||
        cv::norm(reference, *direct, cv::NORM_INF) != 0.0) {
      __builtin_trap();  // the direct decoder changed what the file decodes to
    }
  }
  return 0;
}
