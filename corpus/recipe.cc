#include "corpus/recipe.h"

#include "formats/file_error.h"
#include "readers/reader.h"

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace panconvert {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

// An integer JSON value in [lo, hi] (hi >= 0), read without
// wrapping: get<int>() would turn 4294967304 into 8 and 2^64 - 1 into -1.
bool IntegerIn(const json& value, int64_t lo, int64_t hi, int* out) {
  if (!value.is_number_integer()) return false;
  int64_t v = 0;
  if (value.is_number_unsigned()) {
    const uint64_t u = value.get<uint64_t>();
    if (u > static_cast<uint64_t>(hi)) return false;
    v = static_cast<int64_t>(u);
  } else {
    v = value.get<int64_t>();
  }
  if (v < lo || v > hi) return false;
  *out = static_cast<int>(v);
  return true;
}

// Every error of one recipe names its origin and the field path.
class FieldChecker {
 public:
  FieldChecker(std::string origin, RecipeEnvironment environment)
      : origin_(std::move(origin)), environment_(std::move(environment)) {}

  [[noreturn]] void Fail(const std::string& field,
                         const std::string& reason) const {
    throw std::invalid_argument(origin_ + ": " + field + ": " + reason);
  }

  void OnlyKnownFields(const json& object,
                       const std::string& field,
                       const std::vector<std::string>& known) const {
    if (!object.is_object()) Fail(field, "must be an object");
    for (const auto& [name, value] : object.items()) {
      if (std::find(known.begin(), known.end(), name) == known.end()) {
        std::string list;
        for (const std::string& k : known)
          list += (list.empty() ? "" : ", ") + k;
        Fail(Join(field, name), "unknown field (known: " + list + ")");
      }
    }
  }

  static std::string Join(const std::string& field, const std::string& name) {
    return field.empty() ? name : field + "." + name;
  }

  std::string String(const json& object,
                     const std::string& field,
                     const std::string& name,
                     const std::string& fallback,
                     bool required = false,
                     bool expand = false) const {
    if (!object.contains(name)) {
      if (required) Fail(Join(field, name), "missing (required)");
      return fallback;
    }
    const json& value = object.at(name);
    if (!value.is_string()) Fail(Join(field, name), "must be a string");
    return expand ? Expand(value.get<std::string>(), Join(field, name))
                  : value.get<std::string>();
  }

  uint64_t Unsigned(const json& object,
                    const std::string& field,
                    const std::string& name,
                    uint64_t fallback,
                    uint64_t minimum = 0) const {
    if (!object.contains(name)) return fallback;
    const json& value = object.at(name);
    // Parsed text gives unsigned numbers, programmatic JSON signed ones.
    if (!value.is_number_integer() ||
        (!value.is_number_unsigned() && value.get<int64_t>() < 0)) {
      Fail(Join(field, name), "must be a non-negative integer");
    }
    const uint64_t v = value.get<uint64_t>();
    if (v < minimum) {
      Fail(Join(field, name), "must be >= " + std::to_string(minimum));
    }
    return v;
  }

  bool Bool(const json& object,
            const std::string& field,
            const std::string& name,
            bool fallback) const {
    if (!object.contains(name)) return fallback;
    if (!object.at(name).is_boolean()) {
      Fail(Join(field, name), "must be true or false");
    }
    return object.at(name).get<bool>();
  }

  int Integer(const json& object,
              const std::string& field,
              const std::string& name,
              int fallback) const {
    if (!object.contains(name)) return fallback;
    const json& value = object.at(name);
    if (!value.is_number_integer())
      Fail(Join(field, name), "must be an integer");
    int v = 0;
    if (!IntegerIn(value, -100000, 100000, &v))
      Fail(Join(field, name), "out of range");
    return v;
  }

  double Number(const json& object,
                const std::string& field,
                const std::string& name,
                double fallback,
                double minimum,
                double maximum) const {
    if (!object.contains(name)) return fallback;
    const json& value = object.at(name);
    if (!value.is_number()) Fail(Join(field, name), "must be a number");
    const double v = value.get<double>();
    if (!(v >= minimum && v <= maximum)) {
      std::ostringstream range;
      range << "must be in [" << minimum << ", " << maximum << "]";
      Fail(Join(field, name), range.str());
    }
    return v;
  }

  std::vector<std::string> StringList(const json& object,
                                      const std::string& field,
                                      const std::string& name) const {
    std::vector<std::string> out;
    if (!object.contains(name)) return out;
    const json& value = object.at(name);
    const std::string path = Join(field, name);
    if (!value.is_array()) Fail(path, "must be a list of strings");
    for (size_t i = 0; i < value.size(); ++i) {
      if (!value[i].is_string()) {
        Fail(path + "[" + std::to_string(i) + "]", "must be a string");
      }
      out.push_back(value[i].get<std::string>());
    }
    return out;
  }

  // ${NAME} -> the variable's value; "$$" -> "$".
  std::string Expand(const std::string& text, const std::string& field) const {
    std::string out;
    for (size_t i = 0; i < text.size(); ++i) {
      if (text[i] != '$') {
        out += text[i];
        continue;
      }
      if (i + 1 < text.size() && text[i + 1] == '$') {
        out += '$';
        ++i;
        continue;
      }
      if (i + 1 >= text.size() || text[i + 1] != '{') {
        Fail(field, "'$' must start ${NAME} (write $$ for a dollar sign)");
      }
      const size_t end = text.find('}', i + 2);
      if (end == std::string::npos)
        Fail(field, "unterminated ${ in '" + text + "'");
      const std::string name = text.substr(i + 2, end - i - 2);
      if (name.empty() || !std::all_of(name.begin(), name.end(), [](char c) {
            return std::isalnum(static_cast<unsigned char>(c)) || c == '_';
          })) {
        Fail(field, "bad variable name '${" + name + "}'");
      }
      const std::optional<std::string> value = Lookup(name);
      if (!value) {
        Fail(field,
             "variable " + name + " is not set (used in '" + text + "')");
      }
      out += *value;
      i = end;
    }
    return out;
  }

 private:
  std::optional<std::string> Lookup(const std::string& name) const {
    if (environment_) return environment_(name);
    if (const char* value = std::getenv(name.c_str()))
      return std::string(value);
    return std::nullopt;
  }

  std::string origin_;
  RecipeEnvironment environment_;
};

StereoAugmentation ParseAugmentation(const FieldChecker& check,
                                     const json& object,
                                     const std::string& field) {
  check.OnlyKnownFields(object, field, RecipeAugmentationFields());
  StereoAugmentation a;
  if (object.contains("crop")) {
    const json& crop = object.at("crop");
    if (!crop.is_array() || crop.size() != 2 || !crop[0].is_number_integer() ||
        !crop[1].is_number_integer()) {
      check.Fail(field + ".crop", "must be [height, width] in pixels");
    }
    if (!IntegerIn(crop[0], 8, 16384, &a.crop_height) ||
        !IntegerIn(crop[1], 8, 16384, &a.crop_width)) {
      check.Fail(field + ".crop", "sizes must be in [8, 16384]");
    }
  }
  a.shift_probability = check.Number(
      object, field, "shift_probability", a.shift_probability, 0, 1);
  a.dy_min = check.Integer(object, field, "dy_min", a.dy_min);
  a.dy_max = check.Integer(object, field, "dy_max", a.dy_max);
  if (a.dy_min > a.dy_max) check.Fail(field + ".dy_min", "must be <= dy_max");
  a.rotation_probability = check.Number(
      object, field, "rotation_probability", a.rotation_probability, 0, 1);
  if (object.contains("rotation_k")) {
    const json& ks = object.at("rotation_k");
    if (!ks.is_array() || ks.empty()) {
      check.Fail(field + ".rotation_k", "must be a non-empty list of 1, 2, 3");
    }
    a.rotation_k.clear();
    for (size_t i = 0; i < ks.size(); ++i) {
      int k = 0;
      if (!IntegerIn(ks[i], 1, 3, &k)) {
        check.Fail(field + ".rotation_k[" + std::to_string(i) + "]",
                   "must be 1, 2 or 3 (quarter turns)");
      }
      a.rotation_k.push_back(k);
    }
  }
  return a;
}

}  // namespace

nlohmann::json StereoAugmentation::ToJson() const {
  return {{"crop", {crop_height, crop_width}},
          {"shift_probability", shift_probability},
          {"dy_min", dy_min},
          {"dy_max", dy_max},
          {"rotation_probability", rotation_probability},
          {"rotation_k", rotation_k}};
}

const std::vector<std::string>& RecipeTopLevelFields() {
  static const std::vector<std::string> fields = {"$schema",
                                                  "recipe_version",
                                                  "name",
                                                  "description",
                                                  "seed",
                                                  "shard_samples",
                                                  "flow_codec",
                                                  "stages",
                                                  "augmentation",
                                                  "datasets"};
  return fields;
}

const std::vector<std::string>& RecipeDatasetFields() {
  static const std::vector<std::string> fields = {"name",
                                                  "root",
                                                  "tasks",
                                                  "split",
                                                  "pass",
                                                  "camera",
                                                  "limit",
                                                  "exclusion_file",
                                                  "split_file",
                                                  "pairs_file",
                                                  "follow_symlinks",
                                                  "options",
                                                  "target_samples",
                                                  "weight",
                                                  "stages",
                                                  "augmentation",
                                                  "note"};
  return fields;
}

const std::vector<std::string>& RecipeAugmentationFields() {
  static const std::vector<std::string> fields = {"crop",
                                                  "shift_probability",
                                                  "dy_min",
                                                  "dy_max",
                                                  "rotation_probability",
                                                  "rotation_k"};
  return fields;
}

namespace {

// The tasks a recipe dataset asks for; each must be one the reader emits.
std::set<TaskKind> ParseDatasetTasks(const FieldChecker& check,
                                     const json& d,
                                     const std::string& field,
                                     const RecipeDataset& out,
                                     const ReaderSpec& reader) {
  std::set<TaskKind> kinds;
  const std::vector<std::string> tasks = check.StringList(d, field, "tasks");
  for (size_t t = 0; t < tasks.size(); ++t) {
    const std::string task_field = field + ".tasks[" + std::to_string(t) + "]";
    std::set<TaskKind> parsed;
    try {
      parsed = ParseTaskList(tasks[t]);
    } catch (const std::invalid_argument&) {
      check.Fail(task_field,
                 "unknown task '" + tasks[t] + "' (flow, stereo, posed)");
    }
    const TaskKind kind = *parsed.begin();
    if (!reader.Emits(kind)) {
      check.Fail(task_field, out.name + " does not emit '" + tasks[t] + "'");
    }
    kinds.insert(kind);
  }
  return kinds;
}

// The reader's declared options (and pairs_file, which is one of them),
// checked against the reader's spec.
void ParseDatasetOptions(const FieldChecker& check,
                         const json& d,
                         const std::string& field,
                         const ReaderSpec& reader,
                         RecipeDataset& out) {
  if (d.contains("options")) out.options = d.at("options");
  const std::string pairs_file =
      check.String(d, field, "pairs_file", "", false, /*expand=*/true);
  if (!pairs_file.empty()) {
    if (reader.FindOption("pairs_file") == nullptr) {
      check.Fail(field + ".pairs_file", out.name + " takes no pairs file");
    }
    out.options["pairs_file"] = pairs_file;
  }
  try {
    ReaderOptions declared;
    declared.declared = out.options;
    CheckReaderOptions(reader, declared);
  } catch (const std::invalid_argument& e) {
    check.Fail(field + ".options", e.what());
  }
}

// A dataset's augmentation: the name of a top-level block, or a block.
std::optional<StereoAugmentation> ParseDatasetAugmentation(
    const FieldChecker& check,
    const json& d,
    const std::string& field,
    const std::map<std::string, StereoAugmentation>& named) {
  if (!d.contains("augmentation")) return std::nullopt;
  const json& a = d.at("augmentation");
  if (a.is_string()) {
    const auto it = named.find(a.get<std::string>());
    if (it == named.end()) {
      check.Fail(field + ".augmentation",
                 "no augmentation block named '" + a.get<std::string>() + "'");
    }
    return it->second;
  }
  if (a.is_null()) return std::nullopt;
  return ParseAugmentation(check, a, field + ".augmentation");
}

// datasets[i]; `seen` holds the names listed before it.
RecipeDataset ParseRecipeDataset(
    const FieldChecker& check,
    const json& d,
    const std::string& field,
    const Recipe& recipe,
    const std::map<std::string, StereoAugmentation>& named,
    std::set<std::string>& seen) {
  check.OnlyKnownFields(d, field, RecipeDatasetFields());
  RecipeDataset out;
  out.name = check.String(d, field, "name", "", /*required=*/true);
  const Reader* found = FindReader(out.name);
  if (found == nullptr)
    check.Fail(field + ".name", "unknown dataset '" + out.name + "'");
  if (!seen.insert(out.name).second) {
    check.Fail(field + ".name", "dataset '" + out.name + "' listed twice");
  }
  const ReaderSpec& reader = found->spec();
  out.root =
      check.String(d, field, "root", "", /*required=*/true, /*expand=*/true);
  out.tasks = ParseDatasetTasks(check, d, field, out, reader);
  const auto choice = [&](const std::string& name,
                          const std::vector<std::string_view>& accepted) {
    const std::string value = check.String(d, field, name, "");
    try {
      CheckChoice(out.name, name, value, accepted);
    } catch (const std::invalid_argument& e) {
      check.Fail(field + "." + name, e.what());
    }
    return value;
  };
  out.split = choice("split", reader.splits);
  out.pass = choice("pass", reader.passes);
  out.camera = choice("camera", reader.cameras);
  out.limit = check.Unsigned(d, field, "limit", 0);
  out.exclusion_file =
      check.String(d, field, "exclusion_file", "", false, /*expand=*/true);
  out.split_file =
      check.String(d, field, "split_file", "", false, /*expand=*/true);
  out.follow_symlinks = check.Bool(d, field, "follow_symlinks", false);
  ParseDatasetOptions(check, d, field, reader, out);
  out.target_samples = check.Unsigned(d, field, "target_samples", 0);
  out.weight = check.Number(d, field, "weight", 1.0, 0.0, 1e6);
  out.stages = check.StringList(d, field, "stages");
  for (size_t s = 0; s < out.stages.size(); ++s) {
    if (std::find(recipe.stages.begin(), recipe.stages.end(), out.stages[s]) ==
        recipe.stages.end()) {
      check.Fail(field + ".stages[" + std::to_string(s) + "]",
                 "stage '" + out.stages[s] + "' is not declared in 'stages'");
    }
  }
  if (auto augmentation = ParseDatasetAugmentation(check, d, field, named)) {
    out.stereo_augmentation = std::move(*augmentation);
  }
  check.String(d, field, "note", "");
  return out;
}

}  // namespace

Recipe ParseRecipe(const nlohmann::json& document,
                   const std::string& origin,
                   const RecipeEnvironment& environment) {
  const FieldChecker check(origin, environment);
  check.OnlyKnownFields(document, "", RecipeTopLevelFields());
  if (!document.contains("recipe_version") ||
      document.at("recipe_version") != 1) {
    check.Fail("recipe_version", "must be 1");
  }
  Recipe recipe;
  recipe.name = check.String(document, "", "name", "", /*required=*/true);
  recipe.description = check.String(document, "", "description", "");
  recipe.seed = check.Unsigned(document, "", "seed", 0);
  recipe.shard_samples = check.Unsigned(document, "", "shard_samples", 1000, 1);
  recipe.flow_codec = check.String(document, "", "flow_codec", "npy");
  if (recipe.flow_codec != "npy" && recipe.flow_codec != "kitti16") {
    check.Fail("flow_codec", "must be npy or kitti16");
  }
  recipe.stages = check.StringList(document, "", "stages");

  // Named augmentation blocks that datasets refer to ("augmentation":
  // "stereo_stage2") or an inline block.
  std::map<std::string, StereoAugmentation> named;
  if (document.contains("augmentation")) {
    const json& blocks = document.at("augmentation");
    if (!blocks.is_object()) check.Fail("augmentation", "must be an object");
    for (const auto& [name, block] : blocks.items()) {
      named[name] = ParseAugmentation(check, block, "augmentation." + name);
    }
  }

  if (!document.contains("datasets") || !document.at("datasets").is_array() ||
      document.at("datasets").empty()) {
    check.Fail("datasets", "must be a non-empty list");
  }
  const json& datasets = document.at("datasets");
  std::set<std::string> seen;
  for (size_t i = 0; i < datasets.size(); ++i) {
    recipe.datasets.push_back(
        ParseRecipeDataset(check,
                           datasets[i],
                           "datasets[" + std::to_string(i) + "]",
                           recipe,
                           named,
                           seen));
  }
  return recipe;
}

Recipe LoadRecipe(const std::filesystem::path& path,
                  const RecipeEnvironment& environment) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw FileError(path, "cannot open the recipe");
  std::ostringstream text;
  text << in.rdbuf();
  json document;
  try {
    document = json::parse(text.str());
  } catch (const json::parse_error& e) {
    throw FileError(path, std::string("recipe is not valid JSON: ") + e.what());
  }
  Recipe recipe = ParseRecipe(document, path.string(), environment);
  recipe.path = path;
  return recipe;
}

}  // namespace panconvert
