#!/usr/bin/env bash
#SBATCH --job-name=panconvert-build
#SBATCH --nodes=1
#SBATCH --ntasks=1
# One task of the corpus-build job array (docs/slurm.md): array task I of N
# converts worker I's shards of the recipe's plan. The plan is deterministic, so
# every task computes the same one; shards are published atomically and re-running
# a task keeps the shards that already verify. tools/slurm/submit_build.sh submits
# the array and then build_index.sbatch, which writes the corpus index once every
# task has succeeded.
#
#   sbatch --array=0-$((N - 1)) --cpus-per-task=T \
#     --export=ALL,PANCONVERT_NUM_WORKERS=N build_corpus.sbatch [RECIPE OUT]
#
# Environment (arguments RECIPE and OUT take precedence over the variables):
#   PANCONVERT             the panconvert binary (default: panconvert on PATH)
#   PANCONVERT_RECIPE      the recipe JSON, e.g. manifests/panmatch.json
#   PANCONVERT_OUT         the corpus folder, shared by all tasks (a shared file system)
#   PANCONVERT_DATA        dataset roots, as the recipe refers to ${PANCONVERT_DATA}
#   PANCONVERT_NUM_WORKERS number of workers N of the plan (default: the array's task
#                          count; required when re-running a subset of the tasks,
#                          e.g. --array=3, whose task count is not N)
#   PANCONVERT_THREADS     threads per task (default: SLURM_CPUS_PER_TASK, else 1)
#   PANCONVERT_PROGRESS    json | none (default: json, to the job's output file)
#
# Exits with panconvert's code (DESIGN.md §4: 2 input data errors, 3 I/O or
# environment failure worth a retry), or 1 when the job is misconfigured.
set -euo pipefail

fail() {
  echo "build_corpus.sbatch: $*" >&2
  exit 1
}

recipe=${1:-${PANCONVERT_RECIPE:-}}
out=${2:-${PANCONVERT_OUT:-}}
binary=${PANCONVERT:-panconvert}
[[ -n $recipe ]] || fail "no recipe: pass RECIPE or set PANCONVERT_RECIPE"
[[ -n $out ]] || fail "no output folder: pass OUT or set PANCONVERT_OUT"
[[ -n ${SLURM_ARRAY_TASK_ID:-} ]] ||
  fail "not an array task (SLURM_ARRAY_TASK_ID unset): submit with sbatch --array=0-(N-1)"
command -v "$binary" >/dev/null || fail "panconvert binary '$binary' not found (set PANCONVERT)"

worker=$SLURM_ARRAY_TASK_ID
if [[ -n ${PANCONVERT_NUM_WORKERS:-} ]]; then
  workers=$PANCONVERT_NUM_WORKERS
else
  # Only an array 0..N-1 says what N is; a subset (--array=3, --array=0-9:2)
  # would silently change the plan's split.
  workers=${SLURM_ARRAY_TASK_COUNT:?}
  [[ ${SLURM_ARRAY_TASK_MIN:-0} == 0 && ${SLURM_ARRAY_TASK_MAX:-} == $((workers - 1)) ]] ||
    fail "array ${SLURM_ARRAY_TASK_MIN:-?}-${SLURM_ARRAY_TASK_MAX:-?} with $workers tasks is not 0-(N-1): set PANCONVERT_NUM_WORKERS=N"
fi
[[ $workers =~ ^[1-9][0-9]*$ ]] || fail "PANCONVERT_NUM_WORKERS '$workers' is not a positive integer"
((worker < workers)) || fail "array task $worker is not below the number of workers $workers"
threads=${PANCONVERT_THREADS:-${SLURM_CPUS_PER_TASK:-1}}

echo "build_corpus.sbatch: job ${SLURM_ARRAY_JOB_ID:-?}_${worker} on $(hostname -s):" \
  "worker $worker of $workers, $threads threads, recipe $recipe, out $out" >&2
exec "$binary" build "$recipe" --out "$out" --worker-index "$worker" --num-workers "$workers" \
  --threads "$threads" --progress "${PANCONVERT_PROGRESS:-json}" --json
