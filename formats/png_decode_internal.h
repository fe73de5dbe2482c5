#pragma once

// The parts of DecodePngDirect (formats/png_decode.h) that its tests reach:
// the Paeth predictor and the unfilterers, with the unfilterer as a
// parameter. DecodePngDirect itself uses kWavefront; nothing else chooses
// an unfilterer.

#include <cstdint>
#include <optional>
#include <vector>

namespace panconvert {
namespace internal {

// The Paeth predictor as the decoder computes it (for the exhaustive test).
int PngPaeth(int a, int b, int c);

// Both unfilterers give identical bytes.
enum class PngUnfilter {
  kRowLoop,    // the portable reference: one row after the other
  kWavefront,  // AVX2, 15 rows at once; the row loop where the processor
               // (or the build) lacks AVX2, and for rows beyond 1 MiB
};

// Unfilters `height` rows of a PNG's inflated data (a filter type byte and
// then the row's bytes each; bpp 1, 2, 3, 4, 6 or 8) with `unfilter`,
// returning the rows without their filter bytes; nullopt when a filter type
// is not 0 - 4 (or bpp is none of those).
std::optional<std::vector<uint8_t>> UnfilterPng(
    PngUnfilter unfilter,
    int bpp,
    const std::vector<uint8_t>& rows,
    int height);

}  // namespace internal
}  // namespace panconvert
