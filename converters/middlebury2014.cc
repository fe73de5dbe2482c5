#include "converters/middlebury2014.h"

namespace panconvert {

// PLACEHOLDER (issue 10): no open/synth yet, so the registry keeps it planned.
const DatasetReader& Middlebury2014Reader() {
  static const DatasetReader reader{};
  return reader;
}

}  // namespace panconvert
