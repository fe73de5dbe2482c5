#pragma once

// Typos on the command line, named before anything else: CLI11 would report
// the first *required* option or subcommand it misses ("A subcommand is
// required", "--out is required"), which hides the word the user actually
// mistyped. FindUnknownWord scans the arguments against the registered
// subcommands and their options first.

#include <CLI/CLI.hpp>

#include <string>
#include <vector>

namespace panconvert::tools {

// "unknown command 'flyingchair'; did you mean 'flyingchairs'?" or "unknown
// option '--outt' for 'flyingchairs'; did you mean '--out'?" (without the
// suggestion when nothing is close) for the first word of `args` (argv
// without the program name) that is no subcommand of `app` / no option of
// the chosen subcommand; "" when every word is known. Values (words after
// an option, negative numbers), everything after "--" and the arguments of
// a prefix command (one that passes them on to another program) are not
// judged.
std::string FindUnknownWord(const CLI::App& app,
                            const std::vector<std::string>& args);

}  // namespace panconvert::tools
