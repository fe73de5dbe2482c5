#pragma once

// Progress of every long command on stderr (DESIGN.md §4: progress goes to
// stderr, results to stdout), for any unit of work (named in the singular:
// "sample", "shard", "frame", "view", "pair", "dataset"): a line that rewrites
// itself on a terminal
// ("hypersim: [#####...............] 1200/5000 samples (24%) 35.2/s ETA
// 1m48s, 3 rejected"), a line per percent off a terminal (bar), or one JSON
// document per percent for schedulers and logs (json: label, unit, done,
// total, rejects, per_second, eta_seconds, elapsed_seconds). Modes: auto
// (the bar on a terminal, nothing otherwise), bar, json, none.
//
// CommandProgress joins that display to the interrupt handling of
// tools/interrupt.h: the callback it hands to a library loop returns false
// once SIGINT / SIGTERM is pending, the loop stops at its next item and
// throws ProgressCancelled, and Run() turns that into Interrupted("12 of 40
// samples validated"), which main() prints before exiting 130 / 143.

#include "core/progress.h"
#include "tools/interrupt.h"

#include <CLI/CLI.hpp>

#include <memory>
#include <string>

namespace panconvert {

// Throws std::invalid_argument for an unknown mode. Returns an empty function
// for none (and for auto off a terminal).
ProgressCallback MakeProgressReporter(const std::string& mode,
                                      const std::string& label,
                                      const std::string& unit = "sample");

namespace tools {

// Registers `--progress auto|bar|json|none` (default auto) on `cmd`.
CLI::Option* AddProgressOption(CLI::App* cmd, std::string* mode);

class CommandProgress {
 public:
  // `unit` in the singular; `verb` says what happened to a finished item:
  // "12 of 40 <units> <verb>".
  CommandProgress(const std::string& mode,
                  const std::string& label,
                  std::string unit,
                  std::string verb);

  // Shows each update; returns false once a signal is pending. Copies share
  // this object's state.
  ProgressCallback Callback() const;

  // "12 of 40 samples validated" (the last update seen).
  std::string HowFar() const;

  // Runs `loop`; a ProgressCancelled it throws becomes Interrupted(HowFar()
  // + suffix).
  template <typename Loop>
  auto Run(Loop&& loop, const std::string& suffix = "") const
      -> decltype(loop()) {
    try {
      return loop();
    } catch (const ProgressCancelled&) {
      throw Interrupted(HowFar() + suffix);
    }
  }

 private:
  struct State;
  std::shared_ptr<State> state_;
};

}  // namespace tools
}  // namespace panconvert
