// libFuzzer harness: the 16-bit PNG encodings (KITTI flow and disparity,
// scaled uint16, Virtual KITTI 2 flow, Dynamic Replica, Kubric).
#include "formats/fuzz/fuzz_util.h"
#include "formats/png16.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  const ByteSpan bytes = fuzz::AsSpan(data, size);
  PANCONVERT_FUZZ_TRY((void)ReadKittiFlowPng(bytes, "fuzz.png"));
  PANCONVERT_FUZZ_TRY(
      (void)ReadScaledPng(bytes, "fuzz.png", kKittiDisparityEncoding));
  PANCONVERT_FUZZ_TRY((void)ReadVkitti2FlowPng(bytes, "fuzz.png"));
  PANCONVERT_FUZZ_TRY((void)ReadDynamicReplicaFlowPng(bytes, "fuzz.png"));
  PANCONVERT_FUZZ_TRY((void)ReadDynamicReplicaDepthPng(bytes, "fuzz.png"));
  PANCONVERT_FUZZ_TRY((void)ReadSintelDisparityPng(bytes, "fuzz.png"));
  PANCONVERT_FUZZ_TRY((void)ReadKubricFlowPng(bytes, "fuzz.png", {-4.0, 4.0}));
  return 0;
}
