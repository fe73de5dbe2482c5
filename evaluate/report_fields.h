#pragma once

// Small readers and writers of the JSON fields that the validation and
// inference reports share: a sample's string meta fields, and numbers that
// JSON cannot hold (NaN, infinity) written as null.

#include <nlohmann/json.hpp>

#include <string>

namespace panconvert {

// meta[name] when meta is an object holding a string there, else fallback.
std::string StringField(const nlohmann::json& meta,
                        const char* name,
                        const std::string& fallback);

// `value`, or null when it is not finite.
nlohmann::json NumberOrNull(double value);

}  // namespace panconvert
