#include "converters/dynamic_replica.h"

namespace panconvert {

// PLACEHOLDER (issue 8): no open/synth yet, so the registry keeps it planned.
const DatasetReader& DynamicReplicaReader() {
  static const DatasetReader reader{};
  return reader;
}

}  // namespace panconvert
