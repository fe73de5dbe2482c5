#include "synth/fallingthings.h"

#include "formats/file_error.h"
#include "formats/image.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// The FAT stereo baseline (readme; RAFT-Stereo's loader), the depth unit of
// the uint16 PNGs and the saturated depth code (Z >= 6.5535 m).
constexpr double kBaselineM = 0.06;
constexpr double kDepthUnitM = 1e-4;
constexpr uint16_t kSaturatedDepth = 65535;
constexpr std::string_view kSettingsName = "_camera_settings.json";

// FAT's cameras (_camera_settings.json of the real folders): 960x540, 64
// degrees of horizontal field of view, fx = fy = 480 / tan(32 deg) as float32.
constexpr int kWidth = 960;
constexpr int kHeight = 540;
constexpr double kFocal = 768.16058349609375;

std::string CameraSettingsJson() {
  // The native structure (tab-indented as NDDS writes it), left then right.
  std::string text = "{\n\t\"camera_settings\": [\n";
  for (int i = 0; i < 2; ++i) {
    char block[600];
    std::snprintf(block,
                  sizeof(block),
                  "\t\t{\n"
                  "\t\t\t\"name\": \"%s\",\n"
                  "\t\t\t\"horizontal_fov\": 64,\n"
                  "\t\t\t\"intrinsic_settings\":\n\t\t\t{\n"
                  "\t\t\t\t\"resX\": %d,\n\t\t\t\t\"resY\": %d,\n"
                  "\t\t\t\t\"fx\": %.17g,\n\t\t\t\t\"fy\": %.17g,\n"
                  "\t\t\t\t\"cx\": %d,\n\t\t\t\t\"cy\": %d,\n"
                  "\t\t\t\t\"s\": 0\n\t\t\t},\n"
                  "\t\t\t\"captured_image_size\":\n\t\t\t{\n"
                  "\t\t\t\t\"width\": %d,\n\t\t\t\t\"height\": %d\n"
                  "\t\t\t}\n\t\t}%s\n",
                  i == 0 ? "Left" : "Right",
                  kWidth,
                  kHeight,
                  kFocal,
                  kFocal,
                  kWidth / 2,
                  kHeight / 2,
                  kWidth,
                  kHeight,
                  i == 0 ? "," : "");
    text += block;
  }
  text += "\t]\n}\n";
  return text;
}

// uint16 depth in 1e-4 m: round(z / 1e-4); 0 where the ray hits nothing,
// 65535 where z >= 6.5535 m (saturated, as a 16-bit render target clamps).
cv::Mat QuantisedDepth(const cv::Mat& depth64) {
  cv::Mat raw(depth64.size(), CV_16UC1, cv::Scalar(0));
  for (int y = 0; y < depth64.rows; ++y) {
    for (int x = 0; x < depth64.cols; ++x) {
      const double z = depth64.at<double>(y, x);
      if (!std::isfinite(z) || z <= 0.0) continue;
      const double code = std::round(z / kDepthUnitM);
      raw.at<uint16_t>(y, x) = code >= kSaturatedDepth
                                   ? kSaturatedDepth
                                   : static_cast<uint16_t>(std::max(code, 1.0));
    }
  }
  return raw;
}

}  // namespace

void SynthFallingThings(const SynthOptions& options) {
  StereoRig rig;
  rig.camera.width = kWidth;
  rig.camera.height = kHeight;
  rig.camera.fx = rig.camera.fy = kFocal;
  // cx = 480, cy = 270 in the file = (W - 1) / 2, (H - 1) / 2 here.
  rig.camera.cx = (kWidth - 1) / 2.0;
  rig.camera.cy = (kHeight - 1) / 2.0;
  rig.baseline = kBaselineM;
  const Scene scene = MakeSynthScene(options.seed);
  // Closer than the demo view so most depths stay below the 6.55 m range.
  SynthTrajectoryOptions motion;
  motion.distance_scale = 0.75;
  const std::string settings = CameraSettingsJson();
  SynthFrames frames_written = SynthSequenceFrames(options);
  for (int s = 0; s < options.sequences; ++s) {
    // Even sequences go to mixed/, odd ones to single/<object>/.
    const fs::path folder =
        s % 2 == 0
            ? options.out / "mixed" / ("kitchen_" + std::to_string(s / 2))
            : options.out / "single" / "002_master_chef_can_16k" /
                  ("kitchen_" + std::to_string(s / 2));
    std::error_code error;
    fs::create_directories(folder, error);
    if (error) {
      throw FileError(folder, "cannot create folder: " + error.message());
    }
    WriteFileBytes(folder / kSettingsName, AsBytes(settings));
    const std::vector<Rigid3d> poses =
        SynthTrajectory(options.seed, s, options.frames, motion);
    for (int f = 0; f < options.frames; ++f) {
      rig.left_from_world = poses[static_cast<size_t>(f)];
      const RenderResult left = Render(scene, rig.Left());
      const RenderResult right = Render(scene, rig.Right());
      char frame[16];
      std::snprintf(frame, sizeof(frame), "%06d", f);
      const std::string base = (folder / frame).string();
      WriteFileBytes(base + ".left.jpg", EncodeJpeg(left.image));
      WriteFileBytes(base + ".right.jpg", EncodeJpeg(right.image));
      WriteFileBytes(base + ".left.depth.png",
                     EncodePng(QuantisedDepth(left.depth64)));
      WriteFileBytes(base + ".right.depth.png",
                     EncodePng(QuantisedDepth(right.depth64)));
      frames_written.Written();
    }
  }
}

}  // namespace panconvert
