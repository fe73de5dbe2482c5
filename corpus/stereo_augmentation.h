#pragma once

// Stereo augmentation materialised at build time (DESIGN.md §2 and
// §5, docs/recipes.md): a crop of img0, img1's crop window dy rows lower
// (GT v = -dy), then k counter-clockwise quarter turns of both images and
// the flow (vectors turned with them). core/augment.h does the exact
// geometry; this file draws the parameters and rewrites a converted Sample.
//
// Draws, from SplitMix64::FromSeedAndKey(seed, key) (core/random.h), in this
// order, each only when it applies:
//   shifted = Bernoulli(shift_probability); dy = UniformInt(dy_min, dy_max)
//             when shifted, else 0;
//   rotated = Bernoulli(rotation_probability); k = rotation_k[UniformIndex(
//             size)] when rotated, else 0;
//   crop size ch = min(crop_height, H - |dy|), cw = min(crop_width, W) (a
//             crop larger than the image is clipped to it, recorded);
//   top  = UniformInt(max(0, -dy), H - ch - max(0, dy));
//   left = UniformInt(0, W - cw).
// The same (seed, key) gives the same draws in any process or language.

#include "core/augment.h"
#include "corpus/recipe.h"
#include "pipeline/shard_pipeline.h"

#include <memory>
#include <string_view>

namespace panconvert {

struct AugmentationDraw {
  CropWindow crop0;  // img0's window; img1's is ShiftWindowDown(crop0, dy)
  int dy = 0;
  int k = 0;  // counter-clockwise quarter turns, 0..3

  nlohmann::json ToJson() const;
};

// The parameters for a width x height stereo pair. Throws SampleError when
// the image leaves fewer than 8 rows or columns for the crop.
AugmentationDraw DrawAugmentation(const StereoAugmentation& augmentation,
                                  uint64_t seed,
                                  std::string_view key,
                                  int width,
                                  int height);

// Applies `draw` to a converted stereo sample: images decoded, cropped,
// rotated and encoded as PNG; flow and valid mask exact (core/augment.h);
// meta updated: size0/size1, K0/K1 (crop then turns), T_10 (turned with the
// cameras) where present, "augmentation" (crop windows, dy, k, order,
// seed), and reverse_key renamed reverse_key_before_augmentation (the
// reverse sample has its own draws, so the two no longer share a grid). Throws
// SampleError when the images differ in size.
Sample AugmentStereoSample(const Sample& sample,
                           const AugmentationDraw& draw,
                           uint64_t seed);

// A source whose stereo samples (PlannedSample::task == kStereo) get the
// augmentation; other samples pass through unchanged. ByteOptions adds the
// augmentation block and seed.
std::unique_ptr<SampleSource> AugmentStereoSamples(
    std::unique_ptr<SampleSource> source,
    const StereoAugmentation& augmentation,
    uint64_t seed);

}  // namespace panconvert
