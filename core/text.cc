#include "core/text.h"

#include <algorithm>
#include <cstdio>
#include <tuple>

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

size_t EditDistance(std::string_view a, std::string_view b, size_t bound) {
  const size_t length_gap =
      a.size() > b.size() ? a.size() - b.size() : b.size() - a.size();
  if (length_gap > bound) return length_gap;
  // One row of the dynamic programme: row[j] = distance(a[0, i), b[0, j)).
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diagonal = row[0];
    row[0] = i;
    size_t row_min = row[0];
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t above = row[j];
      row[j] = std::min({above + 1,
                         row[j - 1] + 1,
                         diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = above;
      row_min = std::min(row_min, row[j]);
    }
    if (row_min > bound) return row_min;
  }
  return row[b.size()];
}

std::vector<std::string> NearestStrings(
    const std::vector<std::string>& candidates,
    std::string_view word,
    size_t max_count) {
  if (max_count == 0) return {};
  // (distance, -common prefix, position) of the best so far, sorted.
  std::vector<std::tuple<size_t, int64_t, size_t>> best;
  for (size_t i = 0; i < candidates.size(); ++i) {
    const std::string& candidate = candidates[i];
    const size_t prefix = static_cast<size_t>(
        std::mismatch(
            word.begin(), word.end(), candidate.begin(), candidate.end())
            .first -
        word.begin());
    const size_t worst = best.size() == max_count ? std::get<0>(best.back())
                                                  : static_cast<size_t>(-1);
    const size_t distance = EditDistance(word, candidate, worst);
    const bool near = 2 * distance <= std::max(word.size(), candidate.size());
    if (!near && 2 * prefix < word.size()) continue;
    const auto entry =
        std::make_tuple(distance, -static_cast<int64_t>(prefix), i);
    if (best.size() == max_count && !(entry < best.back())) continue;
    best.insert(std::upper_bound(best.begin(), best.end(), entry), entry);
    if (best.size() > max_count) best.pop_back();
  }
  std::vector<std::string> out;
  for (const auto& entry : best) out.push_back(candidates[std::get<2>(entry)]);
  return out;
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
