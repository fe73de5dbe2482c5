// libFuzzer harness: checked image decoding (PNG / JPEG / PNM / WebP), and a
// differential check of the direct PNG decoder: wherever it takes a file,
// cv::imdecode must decode that file to the same Mat (formats/png_decode.h).
#include "formats/fuzz/fuzz_util.h"
#include "formats/image.h"
#include "formats/png_decode.h"

#include <opencv2/imgcodecs.hpp>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  const ByteSpan bytes = fuzz::AsSpan(data, size);
  PANCONVERT_FUZZ_TRY((void)DecodeImage(bytes, "fuzz.img"));
  bool png = false;
  PANCONVERT_FUZZ_TRY(png = CheckImage(bytes, "fuzz.img").codec ==
                            ImageCodec::kPng);
  if (!png) return 0;
  const std::optional<cv::Mat> direct = DecodePngDirect(bytes, -1);
  if (!direct) return 0;
  const cv::Mat buffer(
      1, static_cast<int>(size), CV_8UC1, const_cast<uint8_t*>(data));
  const cv::Mat reference = cv::imdecode(buffer, cv::IMREAD_UNCHANGED);
  if (reference.empty() || reference.type() != direct->type() ||
      reference.size() != direct->size() ||
      cv::norm(reference, *direct, cv::NORM_INF) != 0.0) {
    __builtin_trap();  // the direct decoder changed what the file decodes to
  }
  return 0;
}
