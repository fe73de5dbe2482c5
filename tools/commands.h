#pragma once

// The subcommands of the panconvert binary. Each Add*Command registers its
// CLI11 subcommand, fills an Options struct from the flags, calls the library
// and prints the Summary. Exit codes (DESIGN.md §4): 0 ok, 1 usage, 2 input
// data error, 3 I/O or environment failure, 4 a check failed.

#include <CLI/CLI.hpp>

#include <string>

namespace panconvert::tools {

inline constexpr int kExitOk = 0;
inline constexpr int kExitUsage = 1;
inline constexpr int kExitDataError = 2;
inline constexpr int kExitIoError = 3;
inline constexpr int kExitCheckFailed = 4;

// Validators for counts and sizes, with a message that names the rule
// ("--limit: must be >= 0, not -1"; CLI11's own Range prints its bounds as
// 300-digit numbers).
CLI::Validator NonNegative();
CLI::Validator Positive();

// The help footer of a command: its examples, one command per line.
void AddExamples(CLI::App* cmd, const std::string& examples);

// Each returns the subcommand; its callback stores the exit code in *exit_code.
CLI::App* AddListCommand(CLI::App& app, int* exit_code);
CLI::App* AddDemoCommand(CLI::App& app, int* exit_code);
CLI::App* AddInfoCommand(CLI::App& app, int* exit_code);
CLI::App* AddVerifyCommand(CLI::App& app, int* exit_code);
CLI::App* AddInspectCommand(CLI::App& app, int* exit_code);
CLI::App* AddValidateCommand(CLI::App& app, int* exit_code);
CLI::App* AddShowCommand(CLI::App& app, int* exit_code);
CLI::App* AddSynthCommand(CLI::App& app, int* exit_code);
CLI::App* AddPairsCommand(CLI::App& app, int* exit_code);
CLI::App* AddBuildCommand(CLI::App& app, int* exit_code);
CLI::App* AddInferCommand(CLI::App& app, int* exit_code);
CLI::App* AddBenchCommand(CLI::App& app, int* exit_code);
// One `panconvert <dataset>` subcommand per registered reader; returns the
// last one added.
CLI::App* AddDatasetCommands(CLI::App& app, int* exit_code);
// A declared reader option's flag name: '_' written '-' ("min_overlap" ->
// "min-overlap").
std::string FlagName(std::string_view option);

}  // namespace panconvert::tools
