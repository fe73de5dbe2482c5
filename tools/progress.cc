#include "tools/progress.h"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <unistd.h>

namespace panconvert {
namespace {

using Clock = std::chrono::steady_clock;

std::string Duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const auto s = static_cast<long long>(seconds + 0.5);
  std::ostringstream out;
  if (s >= 3600)
    out << s / 3600 << "h" << (s % 3600) / 60 << "m";
  else if (s >= 60)
    out << s / 60 << "m" << s % 60 << "s";
  else
    out << s << "s";
  return out.str();
}

struct ReporterState {
  Clock::time_point start = Clock::now();
  Clock::time_point last_print{};
  uint64_t first_done = 0;  // samples kept from an earlier run, not timed
  bool started = false;
  int64_t last_percent = -1;
};

}  // namespace

std::function<bool(const PipelineProgress&)> MakeProgressReporter(
    const std::string& mode, const std::string& label) {
  if (mode != "auto" && mode != "bar" && mode != "json" && mode != "none") {
    throw std::invalid_argument("--progress must be auto, bar, json or none");
  }
  const bool tty = ::isatty(STDERR_FILENO) != 0;
  if (mode == "none" || (mode == "auto" && !tty)) return {};
  const bool as_json = mode == "json";
  auto state = std::make_shared<ReporterState>();
  return [=](const PipelineProgress& p) {
    const Clock::time_point now = Clock::now();
    if (!state->started) {
      state->started = true;
      state->start = now;
      state->first_done = p.done;
    }
    const bool finished = p.done == p.total;
    const int64_t percent =
        p.total == 0 ? 100 : static_cast<int64_t>(100 * p.done / p.total);
    // A terminal line at most 4 times a second; log lines once per percent.
    if (tty && !as_json) {
      if (!finished && now - state->last_print < std::chrono::milliseconds(250))
        return true;
    } else if (percent == state->last_percent && !finished) {
      return true;
    }
    if (finished && percent == state->last_percent && !tty) return true;
    state->last_percent = percent;
    state->last_print = now;
    const double elapsed =
        std::chrono::duration<double>(now - state->start).count();
    const double rate =
        elapsed > 0 ? static_cast<double>(p.done - state->first_done) / elapsed
                    : 0;
    const double eta =
        rate > 0 ? static_cast<double>(p.total - p.done) / rate : NAN;
    if (as_json) {
      nlohmann::json line = {{"dataset", label},
                             {"done", p.done},
                             {"total", p.total},
                             {"rejects", p.rejected},
                             {"samples_per_second", rate},
                             {"elapsed_seconds", elapsed}};
      line["eta_seconds"] =
          std::isfinite(eta) ? nlohmann::json(eta) : nlohmann::json();
      std::cerr << line.dump() << "\n";
      return true;
    }
    char rate_text[32];
    std::snprintf(rate_text, sizeof(rate_text), "%.1f", rate);
    std::cerr << (tty ? "\r\033[K" : "") << label << ": " << p.done << "/"
              << p.total << " (" << percent << "%) " << rate_text
              << " samples/s ETA " << (finished ? "0s" : Duration(eta)) << ", "
              << p.rejected << " rejects" << (tty && !finished ? "" : "\n");
    std::cerr.flush();
    return true;
  };
}

}  // namespace panconvert
