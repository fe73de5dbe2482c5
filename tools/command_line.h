#pragma once

// What the panconvert binary and the benchmark program share around their
// CLI11 table: typos named first, then parsing (which runs the callbacks),
// then the exit code of what was thrown (tools/commands.h).

#include <CLI/CLI.hpp>

namespace panconvert::tools {

// Parses argv with `app` and returns *exit_code (set by the command's
// callback) or the code of the failure: kExitUsage for a typo or a usage
// error, kExitDataError for a FileError, kExitIoError for any other
// exception, 128 + signal for an interrupt. Prints "error: ..." or
// "interrupted: ..." on stderr.
int ParseAndRun(CLI::App& app, int argc, char** argv, const int& exit_code);

}  // namespace panconvert::tools
