#include "tools/commands.h"

#include <string>

namespace panconvert::tools {
namespace {

// `bound_ok` says whether the value is allowed; `rule` is "must be ...".
CLI::Validator NumberRule(bool (*bound_ok)(double),
                          const std::string& rule,
                          const std::string& name) {
  return CLI::Validator(
      [bound_ok, rule](std::string& input) -> std::string {
        double value = 0.0;
        if (!CLI::detail::lexical_cast(input, value))
          return "must be a number, not '" + input + "'";
        return bound_ok(value) ? std::string() : rule + ", not " + input;
      },
      name);
}

}  // namespace

CLI::Validator NonNegative() {
  return NumberRule(
      [](double v) { return v >= 0.0; }, "must be >= 0", "NONNEGATIVE");
}

CLI::Validator Positive() {
  return NumberRule(
      [](double v) { return v > 0.0; }, "must be > 0", "POSITIVE");
}

void AddExamples(CLI::App* cmd, const std::string& examples) {
  cmd->footer(examples + "\n");
}

}  // namespace panconvert::tools
