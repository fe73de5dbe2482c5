#!/usr/bin/env bash
#SBATCH --job-name=panconvert-index
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
# The step after the corpus-build job array (docs/slurm.md): checks that every
# shard of the recipe's plan is published in OUT and writes OUT/<dataset>/index.json
# and OUT/corpus.json. Submit it dependent on the array, so it runs only when every
# array task succeeded:
#
#   sbatch --dependency=afterok:ARRAY_JOB_ID --kill-on-invalid-dep=yes \
#     build_index.sbatch [RECIPE OUT]
#
# Environment as build_corpus.sbatch: PANCONVERT, PANCONVERT_RECIPE, PANCONVERT_OUT,
# PANCONVERT_DATA, PANCONVERT_PROGRESS. Exit code 3 from panconvert names the shards
# that are missing (re-run their array tasks, then this step).
set -euo pipefail

fail() {
  echo "build_index.sbatch: $*" >&2
  exit 1
}

recipe=${1:-${PANCONVERT_RECIPE:-}}
out=${2:-${PANCONVERT_OUT:-}}
binary=${PANCONVERT:-panconvert}
[[ -n $recipe ]] || fail "no recipe: pass RECIPE or set PANCONVERT_RECIPE"
[[ -n $out ]] || fail "no output folder: pass OUT or set PANCONVERT_OUT"
command -v "$binary" >/dev/null || fail "panconvert binary '$binary' not found (set PANCONVERT)"

echo "build_index.sbatch: job ${SLURM_JOB_ID:-?} on $(hostname -s): index of $out (recipe $recipe)" >&2
exec "$binary" build "$recipe" --out "$out" --index --threads "${SLURM_CPUS_PER_TASK:-1}" \
  --progress "${PANCONVERT_PROGRESS:-json}" --json
