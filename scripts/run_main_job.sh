#!/usr/bin/env bash
# Installs the dependencies (idempotent), builds panconvert (Release) and runs the
# main job on its embedded default: every training dataset of
# manifests/synthetic-mini.json is written in its exact native layout by
# `panconvert synth` (rendered by the ray caster, so the ground truth is exact),
# the recipe is built into one corpus (`panconvert build`: plan, convert with the
# stereo augmentation, index), each dataset's shards are verified and validated by
# warping, the corpus is summarised, and the geometry core is checked against
# ray-cast ground truth (`panconvert demo`).
# Every step is printed with the seconds since the start; the package manager's
# and the compiler's output go to a log file (its path is printed first, and
# its last lines when a step fails).
# Exit code: 0 when every step passes, else the failing step's code.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${PANCONVERT_MAIN_OUT:-build/main_job}
recipe=${PANCONVERT_MAIN_RECIPE:-manifests/synthetic-mini.json}
mkdir -p "$out"
log=$(realpath "$out")/setup.log
: >"$log"
start=$(date +%s)
step() { echo "== [$(($(date +%s) - start)) s] $*"; }
# Runs a command with its output appended to $log; on failure shows the log's
# tail and exits with the command's code.
logged() {
  local code=0
  "$@" >>"$log" 2>&1 || code=$?
  if ((code != 0)); then
    echo "failed (exit $code): $*; the last lines of $log:" >&2
    tail -n 40 "$log" >&2
    exit "$code"
  fi
}
echo "package manager and compiler output: $log"
step "install the dependencies (Debian 12 packages; skipped when present)"
logged scripts/install_deps.sh
step "build panconvert (Release)"
logged cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DPANCONVERT_TESTS=OFF
logged cmake --build build -j2 --target panconvert
pc=build/tools/panconvert
export PANCONVERT_DATA="$out/data"
datasets=$(python3 -c 'import json, sys; print(" ".join(d["name"] for d in json.load(open(sys.argv[1]))["datasets"]))' "$recipe")
step "synth: $(echo $datasets | wc -w) datasets in their native layouts"
for ds in $datasets; do
  rm -rf "$PANCONVERT_DATA/$ds"
  $pc synth "$ds" --out "$PANCONVERT_DATA/$ds" --seed 1 >/dev/null
done
step "build $recipe -> $out/corpus"
$pc build "$recipe" --out "$out/corpus"
for ds in $datasets; do
  step "$ds: verify, validate"
  $pc verify "$out/corpus/$ds" | tail -n 1
  $pc validate "$out/corpus/$ds" --report "$out/report/$ds" | tail -n +1
done
step "what the corpus holds"
/usr/bin/env python3 - "$out/corpus/corpus.json" <<'PY'
import json, sys
corpus = json.load(open(sys.argv[1]))
for d in corpus["datasets"]:
    tasks = ", ".join(f"{k} {v}" for k, v in sorted(d["tasks"].items()))
    print(f'  {d["name"]:16s} {d["num_samples"]:4d} samples ({tasks}), {len(d["shardlist"])} shards, '
          f'stages {",".join(d["stages"])}')
for name, stage in corpus["stages"].items():
    print(f'  {name}: {stage["num_samples"]} samples from {len(stage["datasets"])} datasets')
print(f'  total: {corpus["num_samples"]} samples, {corpus["num_rejects"]} rejected')
PY
step "geometry core against ray-cast ground truth"
$pc demo --out "$out/demo"
step "done"
echo "corpus: $out/corpus/corpus.json   validation reports: $out/report/<dataset>/index.html"
