#include "synth/crestereo.h"

#include "core/random.h"
#include "formats/file_error.h"
#include "formats/image.h"
#include "synth/ray_caster.h"
#include "synth/synth_scene.h"

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <system_error>

namespace panconvert {
namespace {

namespace fs = std::filesystem;

// The subsets in the authors' order (dataset_download.sh).
constexpr std::array<const char*, 4> kSubsets = {
    "tree", "shapenet", "reflective", "hole"};

// A UUID-shaped prefix (8-4-4-4-12 hex digits) as the real files have,
// deterministic in (seed, index).
std::string SynthPrefix(uint64_t seed, int index) {
  SplitMix64 random = SplitMix64::FromSeedAndKey(
      seed, "crestereo_prefix_" + std::to_string(index));
  const uint64_t a = random.Next(), b = random.Next();
  char text[40];
  std::snprintf(text,
                sizeof(text),
                "%08x-%04x-%04x-%04x-%012llx",
                static_cast<unsigned>(a >> 32),
                static_cast<unsigned>((a >> 16) & 0xffff),
                static_cast<unsigned>(a & 0xffff),
                static_cast<unsigned>(b >> 48),
                static_cast<unsigned long long>(b & 0xffffffffffffULL));
  return text;
}

// Positive disparity of `reference`'s view from the exact correspondence to
// the other view, quantised to 1/32 px. CREStereo's rendered maps are dense
// (occluded pixels carry their disparity too), so every pixel whose point
// lies in front of the other camera gets a value; 0 only where none exists.
cv::Mat QuantisedDisparity(const StereoResult& stereo,
                           StereoReference reference) {
  return QuantisedDisparityCodes(
      stereo, reference, 32.0, [](CorrespondenceStatus s) {
        return s == CorrespondenceStatus::kValid ||
               s == CorrespondenceStatus::kOutOfView ||
               s == CorrespondenceStatus::kOccluded;
      });
}

}  // namespace

void SynthCreStereo(const SynthOptions& options) {
  // CREStereo has no fixed intrinsics (and none shipped); the real images are
  // 1920x1080, a smaller 16:9 size keeps synth fast.
  StereoRig rig;
  rig.camera.width = 640;
  rig.camera.height = 360;
  rig.camera.fx = rig.camera.fy = 560.0;
  rig.camera.cx = 319.5;
  rig.camera.cy = 179.5;
  rig.baseline = 0.25;
  const Scene scene = MakeSynthScene(options.seed);
  const int pairs = options.sequences * options.frames;
  SynthFrames frames_written(options, static_cast<uint64_t>(pairs));
  for (int i = 0; i < pairs; ++i) {
    const fs::path subset_dir =
        options.out / kSubsets[static_cast<size_t>(i) % kSubsets.size()];
    std::error_code error;
    fs::create_directories(subset_dir, error);
    if (error) {
      throw FileError(subset_dir, "cannot create folder: " + error.message());
    }
    rig.left_from_world = SynthTrajectory(options.seed, i, 1)[0];
    const RayCastCamera left = rig.Left(), right = rig.Right();
    const StereoResult from_left =
        StereoDisparity(scene, rig, StereoReference::kLeft);
    const StereoResult from_right =
        StereoDisparity(scene, rig, StereoReference::kRight);
    const std::string base =
        (subset_dir / SynthPrefix(options.seed, i)).string();
    WriteFileBytes(base + "_left.jpg", EncodeJpeg(Render(scene, left).image));
    WriteFileBytes(base + "_right.jpg", EncodeJpeg(Render(scene, right).image));
    WriteFileBytes(
        base + "_left.disp.png",
        EncodePng(QuantisedDisparity(from_left, StereoReference::kLeft)));
    WriteFileBytes(
        base + "_right.disp.png",
        EncodePng(QuantisedDisparity(from_right, StereoReference::kRight)));
    frames_written.Written();
  }
}

}  // namespace panconvert
