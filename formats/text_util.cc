#include "formats/text_util.h"

#include "formats/file_error.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>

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

}  // namespace panconvert
