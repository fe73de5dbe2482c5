#pragma once

// What every synthetic generator shares: `panconvert synth <dataset>`'s
// options and the progress of the frames it writes. A generator writes a
// small dataset in its exact native layout, rendered by the ray caster
// (synth/ray_caster.h) so that its ground truth is exact; it is the test
// oracle of its dataset's reader and uses none of the reader's code.

#include "core/progress.h"

#include <cstdint>
#include <filesystem>

namespace panconvert {

// Options of `panconvert synth <dataset> --out DIR`.
struct SynthOptions {
  std::filesystem::path out;  // created; the dataset root as the reader wants
  uint64_t seed = 0;
  // Small by default: a handful of frames per sequence, 1-2 sequences. The
  // image size is the dataset's native one wherever the reader relies on
  // fixed intrinsics.
  int sequences = 1;
  int frames = 3;
  // Write the dataset's published TFDS form instead of its raw layout
  // (`panconvert synth kubric --tfds`; only generators that have one).
  bool tfds = false;
  // Called as the generator writes its frames (SynthFrames); returning false
  // stops it (ProgressCancelled), leaving a partial dataset in `out`.
  ProgressCallback progress;
  // Pack the tree as the dataset's official archives (Reader::Synth).
  bool archive = false;
};

// A generator: writes the dataset under options.out.
using SynthGenerator = void (*)(const SynthOptions& options);

// A generator's progress in frames: one time step of a sequence, or one
// pair / scene of a dataset made of those. Constructed with the number of
// frames the generator writes (reports 0 of them); Written() after each
// throws ProgressCancelled once the callback has asked to stop.
class SynthFrames {
 public:
  SynthFrames(const SynthOptions& options, uint64_t total)
      : counter_(options.progress, total), total_(total) {}
  void Written() {
    counter_.Advance();
    if (counter_.done() < total_) counter_.ThrowIfStopped();
  }

 private:
  ProgressCounter counter_;
  uint64_t total_;
};

}  // namespace panconvert
