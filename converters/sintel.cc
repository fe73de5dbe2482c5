#include "converters/sintel.h"

namespace panconvert {

// PLACEHOLDER (issue 10): no open/synth yet, so the registry keeps it planned.
const DatasetReader& SintelReader() {
  static const DatasetReader reader{};
  return reader;
}

}  // namespace panconvert
