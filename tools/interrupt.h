#pragma once

// SIGINT / SIGTERM for long commands (docs/cli.md, "Interrupts"): the
// handler only records the signal; each command polls InterruptRequested()
// at its safe points (between samples, shards, files), stops there, removes
// its own temporary files and exits 128 + signal (130 for SIGINT, 143 for
// SIGTERM) after saying how far it got. A second signal of the same kind
// while stopping restores the default action, so a stuck process can still
// be killed with a second Ctrl-C.

#include <stdexcept>
#include <string>

namespace panconvert::tools {

// Installs the handlers for SIGINT and SIGTERM (idempotent). Called by main()
// before a command runs.
void InstallInterruptHandlers();

// The first signal received (SIGINT or SIGTERM), 0 when none.
int PendingSignal();
inline bool InterruptRequested() { return PendingSignal() != 0; }

// 128 + the pending signal (130 / 143); 130 when none is pending.
int InterruptExitCode();

// Thrown by a command's loop at a safe point once a signal is pending;
// main() prints "interrupted: <what>" and exits InterruptExitCode(). what()
// says how far the command got and how to go on, e.g. "3 of 12 shards
// complete; run the same command again to resume".
class Interrupted : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Throws Interrupted(progress) when a signal is pending.
void ThrowIfInterrupted(const std::string& progress);

}  // namespace panconvert::tools
