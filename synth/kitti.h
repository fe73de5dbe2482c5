#pragma once

// The synthetic KITTI 2012 / 2015 training layouts (readers/kitti.h): left
// and right colour frames _10 / _11, flow_occ / flow_noc and the two
// disparity folders as 16-bit PNG, and a calibration file per frame pair.

#include "synth/generator.h"

namespace panconvert {

void SynthKitti2012(const SynthOptions& options);
void SynthKitti2015(const SynthOptions& options);

}  // namespace panconvert
