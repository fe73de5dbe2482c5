#pragma once

// Small helpers for the line-oriented text readers: line splitting with
// line numbers in errors, strict number parsing (std::from_chars, locale
// independent), and a bound on line length and count so a binary file fed to
// a text reader fails fast.

#include <filesystem>
#include <istream>
#include <string>
#include <string_view>
#include <vector>

namespace panconvert {

inline constexpr size_t kMaxTextLineBytes = size_t{1} << 20;
inline constexpr size_t kMaxTextLines = size_t{1} << 24;

// Reads the next line (without "\n" / "\r\n"); false at end of stream.
// Throws FileError when a line is longer than kMaxTextLineBytes or contains
// a NUL byte (binary data).
bool ReadTextLine(std::istream& in,
                  const std::filesystem::path& name,
                  size_t& line_number,
                  std::string& line);

// Splits on spaces/tabs (runs collapse).
std::vector<std::string_view> SplitWhitespace(std::string_view text);
std::string_view Trim(std::string_view text);

// Strict parses; throw FileError("<name>:<line>: <what> '<text>' is not ...").
double ParseDouble(std::string_view text,
                   const std::filesystem::path& name,
                   size_t line,
                   const std::string& what);
int64_t ParseInt64(std::string_view text,
                   const std::filesystem::path& name,
                   size_t line,
                   const std::string& what);

[[noreturn]] void FailAtLine(const std::filesystem::path& name,
                             size_t line,
                             const std::string& reason);

// Formats a double so that parsing it back gives the same value (%.17g).
std::string FormatDouble(double value);

}  // namespace panconvert
