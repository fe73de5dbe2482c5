#include "converters/autoflow.h"

namespace panconvert {

// PLACEHOLDER (issue 8): no open/synth yet, so the registry keeps it planned.
const DatasetReader& AutoFlowReader() {
  static const DatasetReader reader{};
  return reader;
}

}  // namespace panconvert
