#include "converters/spring.h"

namespace panconvert {

const DatasetReader& SpringReader() {
  static const DatasetReader reader{};
  return reader;
}

}  // namespace panconvert
