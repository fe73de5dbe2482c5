#include "tools/unknown_words.h"

#include "core/text.h"

#include <cstdlib>

namespace panconvert::tools {
namespace {

// "--out", "-o" ... of every option of `app`, and its help flag.
std::vector<std::string> OptionNames(const CLI::App& app) {
  std::vector<std::string> names;
  for (const CLI::Option* option :
       app.get_options([](const CLI::Option*) { return true; })) {
    for (const std::string& name : option->get_lnames())
      names.push_back("--" + name);
    for (const std::string& name : option->get_snames())
      names.push_back("-" + name);
  }
  return names;
}

bool IsNumber(const std::string& word) {
  char* end = nullptr;
  std::strtod(word.c_str(), &end);
  return end != word.c_str() && *end == '\0';
}

std::string Suggestion(const std::string& word,
                       const std::vector<std::string>& candidates) {
  const std::string nearest = NearestWord(word, candidates);
  return nearest.empty() ? "" : "; did you mean '" + nearest + "'?";
}

}  // namespace

std::string FindUnknownWord(const CLI::App& app,
                            const std::vector<std::string>& args) {
  std::vector<std::string> commands;
  for (const CLI::App* sub : app.get_subcommands({})) {
    commands.push_back(sub->get_name());
  }
  // An app without subcommands (the benchmark program) is its own command.
  const CLI::App* command = commands.empty() ? &app : nullptr;
  for (const std::string& word : args) {
    if (word == "--") return "";
    const std::string name = word.substr(0, word.find('='));
    const bool is_option = word.size() > 1 && word[0] == '-' && !IsNumber(word);
    if (command == nullptr) {
      if (is_option) {
        if (app.get_option_no_throw(name) != nullptr) continue;
        return "unknown option '" + name + "'" +
               Suggestion(name, OptionNames(app));
      }
      for (const CLI::App* sub : app.get_subcommands({})) {
        if (sub->check_name(word)) command = sub;
      }
      if (command == nullptr) {
        return "unknown command '" + word + "'" + Suggestion(word, commands) +
               " (panconvert --help lists the commands)";
      }
      // A command that hands its arguments to another program (bench) has
      // them judged there.
      if (command->get_prefix_command()) return "";
      continue;
    }
    if (!is_option || command->get_option_no_throw(name) != nullptr) continue;
    const std::string named =
        command == &app ? app.get_name() : "panconvert " + command->get_name();
    return "unknown option '" + name + "' for '" + command->get_name() + "'" +
           Suggestion(name, OptionNames(*command)) + " (" + named +
           " --help lists its options)";
  }
  return "";
}

}  // namespace panconvert::tools
