// libFuzzer harness: recipe documents (corpus/recipe.h ParseRecipe).
// Invalid JSON is not the recipe parser's business (nlohmann's parse fails
// cleanly); every parsed document must give a Recipe or a
// std::invalid_argument / FileError naming the field.
#include "corpus/recipe.h"
#include "formats/fuzz/fuzz_util.h"

#include <nlohmann/json.hpp>

#include <optional>
#include <stdexcept>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace panconvert;
  const nlohmann::json document = nlohmann::json::parse(
      data, data + size, /*cb=*/nullptr, /*allow_exceptions=*/false);
  if (document.is_discarded()) return 0;
  // ${VAR} resolves for names starting with 'D' (so both paths are reached),
  // deterministically and without touching the real environment.
  const RecipeEnvironment environment =
      [](const std::string& name) -> std::optional<std::string> {
    if (!name.empty() && name[0] == 'D') return "/data/" + name;
    return std::nullopt;
  };
  try {
    (void)ParseRecipe(document, "fuzz.json", environment);
  } catch (const std::invalid_argument&) {
  } catch (const FileError&) {
  }
  return 0;
}
