#include "converters/booster.h"

namespace panconvert {

const DatasetReader& BoosterReader() {
  static const DatasetReader reader{};
  return reader;
}

}  // namespace panconvert
