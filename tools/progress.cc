#include "tools/progress.h"

#include "core/text.h"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <unistd.h>
#include <utility>

namespace panconvert {
namespace {

using Clock = std::chrono::steady_clock;

constexpr int kBarWidth = 20;

std::string Eta(double seconds) {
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
  uint64_t first_done = 0;  // items kept from an earlier run, not timed
  bool started = false;
  int64_t last_percent = -1;
};

// "[#####...............] 1200/5000 samples (24%) 35.2/s ETA 1m48s".
std::string BarLine(const std::string& label,
                    const std::string& unit,
                    const ProgressUpdate& p,
                    int64_t percent,
                    double rate,
                    double eta) {
  const int filled = static_cast<int>(percent * kBarWidth / 100);
  char rate_text[32];
  std::snprintf(rate_text, sizeof(rate_text), "%.1f", rate);
  std::ostringstream line;
  line << label << ": [" << std::string(filled, '#')
       << std::string(kBarWidth - filled, '.') << "] " << p.done << "/"
       << p.total << " " << Plural(unit) << " (" << percent << "%) "
       << rate_text << "/s ETA " << (p.done == p.total ? "0s" : Eta(eta));
  if (p.rejected > 0) line << ", " << p.rejected << " rejected";
  return line.str();
}

}  // namespace

ProgressCallback MakeProgressReporter(const std::string& mode,
                                      const std::string& label,
                                      const std::string& unit) {
  if (mode != "auto" && mode != "bar" && mode != "json" && mode != "none") {
    throw std::invalid_argument("--progress must be auto, bar, json or none");
  }
  const bool tty = ::isatty(STDERR_FILENO) != 0;
  if (mode == "none" || (mode == "auto" && !tty)) return {};
  const bool as_json = mode == "json";
  auto state = std::make_shared<ReporterState>();
  return [=](const ProgressUpdate& p) {
    const Clock::time_point now = Clock::now();
    if (!state->started) {
      state->started = true;
      state->start = now;
      state->first_done = p.done;
    }
    const bool finished = p.done >= p.total;
    const int64_t percent =
        p.total == 0 ? 100 : static_cast<int64_t>(100 * p.done / p.total);
    // A terminal line at most 4 times a second; log lines once per percent.
    if (tty && !as_json) {
      if (!finished && now - state->last_print < std::chrono::milliseconds(250))
        return true;
    } else if (percent == state->last_percent) {
      return true;
    }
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
      nlohmann::json line = {{"label", label},
                             {"unit", Plural(unit)},
                             {"done", p.done},
                             {"total", p.total},
                             {"rejects", p.rejected},
                             {"per_second", rate},
                             {"elapsed_seconds", elapsed}};
      line["eta_seconds"] =
          std::isfinite(eta) ? nlohmann::json(eta) : nlohmann::json();
      std::cerr << line.dump() << "\n";
      return true;
    }
    std::cerr << (tty ? "\r\033[K" : "")
              << BarLine(label, unit, p, percent, rate, eta)
              << (tty && !finished ? "" : "\n");
    std::cerr.flush();
    return true;
  };
}

namespace tools {

struct CommandProgress::State {
  ProgressCallback show;
  std::string unit;
  std::string verb;
  ProgressUpdate last;
};

CLI::Option* AddProgressOption(CLI::App* cmd, std::string* mode) {
  return cmd
      ->add_option("--progress",
                   *mode,
                   "Progress on stderr: auto (a bar on a terminal, nothing "
                   "otherwise), bar, json (one JSON line per percent) or none")
      ->check(CLI::IsMember({"auto", "bar", "json", "none"}))
      ->capture_default_str();
}

CommandProgress::CommandProgress(const std::string& mode,
                                 const std::string& label,
                                 std::string unit,
                                 std::string verb)
    : state_(std::make_shared<State>()) {
  state_->show = MakeProgressReporter(mode, label, unit);
  state_->unit = std::move(unit);
  state_->verb = std::move(verb);
}

ProgressCallback CommandProgress::Callback() const {
  std::shared_ptr<State> state = state_;
  return [state](const ProgressUpdate& update) {
    state->last = update;
    if (state->show) state->show(update);
    return !InterruptRequested();
  };
}

std::string CommandProgress::HowFar() const {
  return std::to_string(state_->last.done) + " of " +
         CountOf(state_->last.total, state_->unit) + " " + state_->verb;
}

}  // namespace tools
}  // namespace panconvert
