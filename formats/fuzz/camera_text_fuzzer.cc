// libFuzzer harness: calib.txt, TartanAir poses, Virtual KITTI 2 text files,
// Spring intrinsics.txt, KITTI calibration rows.
#include "formats/camera_text.h"
#include "formats/fuzz/fuzz_util.h"

#include <sstream>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  const std::string text = fuzz::AsString(data, size);
  {
    std::istringstream in(text);
    PANCONVERT_FUZZ_TRY((void)ReadMiddleburyCalib(in, "calib.txt"));
  }
  {
    std::istringstream in(text);
    PANCONVERT_FUZZ_TRY((void)ReadTartanAirPoses(in, "pose_left.txt"));
  }
  {
    std::istringstream in(text);
    PANCONVERT_FUZZ_TRY((void)ReadVkitti2Intrinsics(in, "intrinsic.txt"));
  }
  {
    std::istringstream in(text);
    PANCONVERT_FUZZ_TRY((void)ReadVkitti2Extrinsics(in, "extrinsic.txt"));
  }
  {
    std::istringstream in(text);
    PANCONVERT_FUZZ_TRY((void)ReadSpringIntrinsics(in, "intrinsics.txt"));
  }
  {
    std::istringstream in(text);
    PANCONVERT_FUZZ_TRY({
      const KittiCalib calib = ReadKittiCalib(in, "000000.txt");
      for (const auto& row : calib.rows) {
        try {
          (void)KittiCameraFromProjection(calib, row.first);
        } catch (const FileError&) {
        }
      }
    });
  }
  return 0;
}
