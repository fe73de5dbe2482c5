#include "evaluate/report_fields.h"

#include <cmath>

namespace panconvert {

std::string StringField(const nlohmann::json& meta,
                        const char* name,
                        const std::string& fallback) {
  if (meta.is_object() && meta.contains(name) && meta[name].is_string())
    return meta[name].get<std::string>();
  return fallback;
}

nlohmann::json NumberOrNull(double value) {
  return std::isfinite(value) ? nlohmann::json(value) : nlohmann::json();
}

}  // namespace panconvert
