#include "tools/command_line.h"

#include "core/progress.h"
#include "formats/file_error.h"
#include "tools/commands.h"
#include "tools/interrupt.h"
#include "tools/unknown_words.h"

#include <exception>
#include <iostream>
#include <string>
#include <vector>

namespace panconvert::tools {

int ParseAndRun(CLI::App& app, int argc, char** argv, const int& exit_code) {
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
  } catch (const ProgressCancelled& e) {
    // A library loop stopped by a signal whose command did not say how far
    // (a command normally turns this into Interrupted first).
    std::cerr << "interrupted: " << e.what() << "\n";
    return InterruptExitCode();
  } catch (const FileError& e) {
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

}  // namespace panconvert::tools
