#!/usr/bin/env bash
# Fails when a tracked C++ file is not formatted with clang-format 14 and the
# repository's .clang-format. With --fix, formats the files in place.
set -euo pipefail
cd "$(dirname "$0")/.."
fmt=$(command -v clang-format-14 || command -v clang-format || true)
[[ -n $fmt ]] || { echo "clang-format 14 is not installed" >&2; exit 3; }
"$fmt" --version | grep -q 'version 14\.' || { echo "need clang-format 14, got: $("$fmt" --version)" >&2; exit 3; }
mapfile -t files < <(git ls-files '*.h' '*.cc' 2>/dev/null || find core formats converters tools tests -name '*.h' -o -name '*.cc')
if [[ ${1:-} == --fix ]]; then
  "$fmt" -i "${files[@]}"
  exit 0
fi
report=$(mktemp)
if ! "$fmt" --dry-run --Werror "${files[@]}" 2>"$report"; then
  head -n 40 "$report" >&2
  echo "clang-format: files above are not formatted; run scripts/check_format.sh --fix" >&2
  exit 1
fi
echo "clang-format: ${#files[@]} files formatted"
