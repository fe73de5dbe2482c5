#pragma once

// The synthetic CVO layout (readers/cvo.h): cvo_train.lmdb and
// cvo_test.lmdb whose values are pa.serialize numpy arrays (frames, blurred
// frames, adjacent and from-frame-0 flows as uint16 codes) plus the
// bookkeeping keys. 128x128 frames instead of CVO's 512x512 (the reader
// relies on no intrinsics), 7 frames per video, this camera and this motion.

#include "core/camera.h"
#include "synth/generator.h"
#include "synth/synth_scene.h"

#include <cstdint>
#include <filesystem>
#include <string>

namespace panconvert {

void SynthCvo(const SynthOptions& options);

// How the values of a CVO database are serialised: pa.serialize (the
// authors' release, what SynthCvo writes) or pickle.dumps (the
// cvo_test.lmdb DOT and DELTA distribute, whose loaders call pickle.loads).
enum class CvoValueEncoding { kPyarrowLegacy, kPickle };

// One database of `videos` videos of `split` ("train" or "test"), the same
// frames and flows SynthCvo writes, values in `encoding`.
void WriteCvoLmdb(const std::filesystem::path& path,
                  const std::string& split,
                  int videos,
                  uint64_t seed,
                  CvoValueEncoding encoding);

inline constexpr int kCvoSynthSize = 128;
inline constexpr int kCvoFrames = 7;
PinholeCamera CvoSynthCamera();
SynthTrajectoryOptions CvoSynthMotion();
// The trajectory SynthTrajectory draws for video `index` of `split`
// ("train" videos 0.., "test" videos 1000..).
int CvoSynthSequence(const std::string& split, int index);

}  // namespace panconvert
