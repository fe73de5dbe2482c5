#include "converters/kitti.h"

namespace panconvert {

// PLACEHOLDER (issue 10): no open/synth yet, so the registry keeps them
// planned.
const DatasetReader& Kitti2012Reader() {
  static const DatasetReader reader{};
  return reader;
}
const DatasetReader& Kitti2015Reader() {
  static const DatasetReader reader{};
  return reader;
}

}  // namespace panconvert
