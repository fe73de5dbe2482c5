// panconvert: one binary, a table of subcommands (tools/commands.h).

#include "core/progress.h"
#include "formats/file_error.h"
#include "tools/allocator.h"
#include "tools/commands.h"
#include "tools/interrupt.h"
#include "tools/unknown_words.h"

#include <exception>
#include <iostream>
#include <string>
#include <vector>

namespace {

using namespace panconvert::tools;  // NOLINT(google-build-using-namespace)

struct CommandEntry {
  CLI::App* (*add)(CLI::App&, int*);
};

// Every subcommand, in the order `--help` lists them.
constexpr CommandEntry kCommands[] = {
    {AddListCommand},
    {AddDemoCommand},
    {AddInfoCommand},
    {AddVerifyCommand},
    {AddInspectCommand},
    {AddValidateCommand},
    {AddShowCommand},
    {AddSynthCommand},
    {AddPairsCommand},
    {AddBuildCommand},
    {AddInferCommand},
    {AddBenchCommand},
    {AddDatasetCommands},
};

}  // namespace

int main(int argc, char** argv) {
  TuneAllocator();  // before any thread exists
  InstallInterruptHandlers();
  CLI::App app{
      "panconvert: converts stereo, optical-flow and posed-depth datasets into "
      "one optical-flow corpus with exact geometry"};
  app.set_version_flag("--version",
                       std::string("panconvert ") + PANCONVERT_VERSION);
  app.require_subcommand(1);
  // Every --help shows each option's default (subcommands inherit this).
  app.option_defaults()->always_capture_default();
  AddExamples(
      &app,
      "Examples:\n"
      "  panconvert list\n"
      "  panconvert synth sintel --out /tmp/sintel\n"
      "  panconvert sintel --root /tmp/sintel --out /tmp/sintel-shards\n"
      "  panconvert validate /tmp/sintel-shards\n"
      "panconvert COMMAND --help shows a command's options.");
  int exit_code = kExitOk;
  for (const CommandEntry& entry : kCommands) entry.add(app, &exit_code);
  const std::string unknown =
      FindUnknownWord(app, std::vector<std::string>(argv + 1, argv + argc));
  if (!unknown.empty()) {
    std::cerr << "error: " << unknown << "\n";
    return kExitUsage;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version are "errors" with exit code 0.
    const int code = app.exit(e);
    return code == 0 ? kExitOk : kExitUsage;
  } catch (const Interrupted& e) {
    std::cerr << "interrupted: " << e.what() << "\n";
    return InterruptExitCode();
  } catch (const panconvert::ProgressCancelled& e) {
    // A library loop stopped by a signal whose command did not say how far
    // (a command normally turns this into Interrupted first).
    std::cerr << "interrupted: " << e.what() << "\n";
    return InterruptExitCode();
  } catch (const panconvert::FileError& e) {
    std::cerr << "error: " << e.what() << "\n";
    return kExitDataError;
  } catch (const std::invalid_argument& e) {
    std::cerr << "error: " << e.what() << "\n";
    return kExitUsage;
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return kExitIoError;
  }
  return exit_code;
}
