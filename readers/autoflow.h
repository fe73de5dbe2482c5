#pragma once

// AutoFlow (Sun et al. 2021, static_40k release; docs/datasets/autoflow.md):
// static_40k_png_{1..4}_of_4/<sample>/im0.png, im1.png, forward.flo, one
// forward pair im0 -> im1 per sample folder (layout as hmorimitsu/ptlflow's
// AutoFlowDataset reads it). The optional split file lists validation sample
// names one per line (ptlflow's AutoFlow_val.txt format). Its generator is
// synth/autoflow.h.

#include "readers/reader.h"

namespace panconvert {

const Reader& AutoFlowReader();

}  // namespace panconvert
