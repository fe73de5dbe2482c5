#include "tools/interrupt.h"

#include <atomic>
#include <csignal>

namespace panconvert::tools {
namespace {

std::atomic<int> pending_signal{0};

extern "C" void OnInterrupt(int signal_number) {
  int expected = 0;
  if (!pending_signal.compare_exchange_strong(expected, signal_number)) {
    // Second signal while stopping: the default action (terminate).
    std::signal(signal_number, SIG_DFL);
    std::raise(signal_number);
  }
}

}  // namespace

void InstallInterruptHandlers() {
  struct sigaction action = {};
  action.sa_handler = OnInterrupt;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

int PendingSignal() { return pending_signal.load(std::memory_order_relaxed); }

int InterruptExitCode() {
  const int signal_number = PendingSignal();
  return 128 + (signal_number == 0 ? SIGINT : signal_number);
}

void ThrowIfInterrupted(const std::string& progress) {
  if (InterruptRequested()) throw Interrupted(progress);
}

}  // namespace panconvert::tools
