#!/usr/bin/env bash
# Installs the dependencies (idempotent), builds and runs every test:
#  1. formatting check (clang-format 14),
#  2. GCC Release build, all ctest tests (the heavy label excluded), then the
#     Slurm job-array test on a real one-node cluster (label slurm),
#  3. Clang 14 ASan + UBSan build with the libFuzzer harnesses, the whole test
#     suite again (end-to-end scripts included) and a short fuzz smoke run
#     (label fuzz).
# PANCONVERT_SKIP_SANITIZER=1 skips step 3 for a quick local run.
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
stamp() { echo "== [$(($(date +%s) - start)) s] $*"; }
# The package manager's output goes to a log (the compiler's and the tests'
# stay on the console: CI reads them).
mkdir -p build
deps_log=$PWD/build/install_deps.log
stamp "install the dependencies (package manager output: $deps_log)"
if ! PANCONVERT_DEV_TOOLS=1 scripts/install_deps.sh >"$deps_log" 2>&1; then
  tail -n 40 "$deps_log" >&2
  exit 1
fi

stamp "format check"
scripts/check_format.sh

stamp "gcc release build"
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DPANCONVERT_WERROR=ON >/dev/null
cmake --build build -j2
stamp "gcc tests"
ctest --test-dir build -j2 --output-on-failure --label-exclude 'heavy|fuzz|slurm'
stamp "slurm: a real one-node cluster runs a 3-task job array (docs/slurm.md)"
ctest --test-dir build --output-on-failure --label-regex slurm

if [[ ${PANCONVERT_SKIP_SANITIZER:-0} != 1 ]]; then
  stamp "clang asan+ubsan build (with fuzzers)"
  # -O1 with line tables only, as the sanitizer documentation suggests:
  # stack traces keep file:line, and the build takes about half the time of
  # -O2 -g (one converter: 29 s against 58 s).
  cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -gline-tables-only -DNDEBUG" \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -gline-tables-only -DNDEBUG" \
    -DCMAKE_C_COMPILER=clang-14 -DCMAKE_CXX_COMPILER=clang++-14 \
    -DPANCONVERT_SANITIZE=ON -DPANCONVERT_FUZZERS=ON -DPANCONVERT_BENCHMARKS=OFF >/dev/null
  cmake --build build-asan -j2
  stamp "asan+ubsan tests"
  export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1
  export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
  # The whole suite, end-to-end scripts included; their `panconvert synth`
  # calls (test inputs from the ray caster, the slowest part under the
  # sanitizers) use the GCC build's binary, every command under test the
  # sanitized one.
  export PANCONVERT_SYNTH_TOOL=$PWD/build/tools/panconvert
  ctest --test-dir build-asan -j2 --output-on-failure --label-exclude 'heavy|fuzz|slurm'
  stamp "fuzz smoke"
  ctest --test-dir build-asan -j1 --output-on-failure --label-regex fuzz
fi
stamp "done"
