#include "formats/text_util.h"

#include "formats/file_error.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <tuple>

namespace panconvert {

void FailAtLine(const std::filesystem::path& name,
                size_t line,
                const std::string& reason) {
  throw FileError(name, "line " + std::to_string(line) + ": " + reason);
}

bool ReadTextLine(std::istream& in,
                  const std::filesystem::path& name,
                  size_t& line_number,
                  std::string& line) {
  line.clear();
  if (in.peek() == std::char_traits<char>::eof()) return false;
  ++line_number;
  if (line_number > kMaxTextLines)
    FailAtLine(name, line_number, "too many lines");
  char c;
  while (in.get(c)) {
    if (c == '\n') break;
    if (c == '\0')
      FailAtLine(name, line_number, "NUL byte: binary data in a text file");
    line.push_back(c);
    if (line.size() > kMaxTextLineBytes) {
      FailAtLine(name, line_number, "line longer than 1 MiB");
    }
  }
  if (!line.empty() && line.back() == '\r') line.pop_back();
  return true;
}

std::vector<std::string_view> SplitWhitespace(std::string_view text) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < text.size()) {
    while (i < text.size() && (text[i] == ' ' || text[i] == '\t')) ++i;
    const size_t start = i;
    while (i < text.size() && text[i] != ' ' && text[i] != '\t') ++i;
    if (i > start) out.push_back(text.substr(start, i - start));
  }
  return out;
}

std::string_view Trim(std::string_view text) {
  const char* ws = " \t\r\n";
  const size_t a = text.find_first_not_of(ws);
  if (a == std::string_view::npos) return {};
  const size_t b = text.find_last_not_of(ws);
  return text.substr(a, b - a + 1);
}

double ParseDouble(std::string_view text,
                   const std::filesystem::path& name,
                   size_t line,
                   const std::string& what) {
  std::string_view t = text;
  if (!t.empty() && t.front() == '+') t.remove_prefix(1);
  double value = 0.0;
  const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), value);
  if (t.empty() || ec != std::errc() || ptr != t.data() + t.size()) {
    FailAtLine(
        name,
        line,
        what + " '" + std::string(text.substr(0, 40)) + "' is not a number");
  }
  return value;
}

int64_t ParseInt64(std::string_view text,
                   const std::filesystem::path& name,
                   size_t line,
                   const std::string& what) {
  int64_t value = 0;
  const auto [ptr, ec] =
      std::from_chars(text.data(), text.data() + text.size(), value);
  if (text.empty() || ec != std::errc() || ptr != text.data() + text.size()) {
    FailAtLine(
        name,
        line,
        what + " '" + std::string(text.substr(0, 40)) + "' is not an integer");
  }
  return value;
}

std::string FormatDouble(double value) {
  char buffer[64];
  const auto [ptr, ec] = std::to_chars(buffer, buffer + sizeof(buffer), value);
  return std::string(buffer, ec == std::errc() ? ptr : buffer);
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

}  // namespace panconvert
