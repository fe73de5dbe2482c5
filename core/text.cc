#include "core/text.h"

#include <algorithm>
#include <cstdio>

namespace panconvert {

std::string Plural(std::string_view singular) {
  std::string plural(singular);
  if (!plural.ends_with("s")) plural += "s";
  return plural;
}

std::string CountOf(uint64_t n, std::string_view singular) {
  return std::to_string(n) + " " +
         (n == 1 ? std::string(singular) : Plural(singular));
}

std::string Seconds(double seconds) {
  char text[64];
  std::snprintf(text, sizeof(text), "%.2f s", seconds);
  return text;
}

size_t EditDistance(std::string_view a, std::string_view b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diagonal = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t above = row[j];
      row[j] = std::min({row[j] + 1,
                         row[j - 1] + 1,
                         diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = above;
    }
  }
  return row[b.size()];
}

std::string NearestWord(std::string_view word,
                        const std::vector<std::string>& candidates) {
  std::string best;
  size_t best_distance = 0;
  for (const std::string& candidate : candidates) {
    const size_t distance = EditDistance(word, candidate);
    const size_t longer = std::max(word.size(), candidate.size());
    const bool close = distance <= std::max<size_t>(1, longer / 3) ||
                       (!word.empty() && candidate.starts_with(word));
    if (!close) continue;
    if (best.empty() || distance < best_distance) {
      best = candidate;
      best_distance = distance;
    }
  }
  return best;
}

}  // namespace panconvert
