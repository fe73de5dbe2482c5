#pragma once

// The registry of datasets: every reader panconvert has, one line each in
// registry.cc. The CLI's dataset subcommands, `panconvert list`, `panconvert
// synth`, recipes and the conformance suite all take their datasets from it.

#include "readers/reader.h"

#include <span>
#include <string_view>

namespace panconvert {

// Every reader, training sets first in the order of the paper's table.
std::span<const Reader* const> Readers();

// nullptr when `name` is not registered.
const Reader* FindReader(std::string_view name);

// Like FindReader but throws std::invalid_argument listing the known names.
const Reader& GetReader(std::string_view name);

}  // namespace panconvert
