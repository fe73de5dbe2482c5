#include "converters/eth3d.h"

namespace panconvert {

// PLACEHOLDER (issue 10): no open/synth yet, so the registry keeps it planned.
const DatasetReader& Eth3dReader() {
  static const DatasetReader reader{};
  return reader;
}

}  // namespace panconvert
