// panconvert: one binary, a table of subcommands (tools/commands.h).

#include "tools/allocator.h"
#include "tools/command_line.h"
#include "tools/commands.h"
#include "tools/interrupt.h"

#include <string>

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
  return ParseAndRun(app, argc, argv, exit_code);
}
