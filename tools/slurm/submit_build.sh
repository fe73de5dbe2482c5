#!/usr/bin/env bash
# Submits a corpus build to Slurm (docs/slurm.md): a job array of N workers
# (build_corpus.sbatch, tasks 0..N-1) and the index step (build_index.sbatch)
# dependent on the whole array succeeding. Prints the two job ids on stdout:
#
#   array_job=1234
#   index_job=1235
#
# Usage:
#   submit_build.sh --workers N --recipe RECIPE.json --out DIR [options] [-- SBATCH_ARGS...]
# Options:
#   --panconvert BIN   the binary the tasks run (default: panconvert on PATH),
#                      resolved to an absolute path here
#   --data DIR         exported as PANCONVERT_DATA (default: the current PANCONVERT_DATA)
#   --threads T        CPUs per array task and panconvert --threads (default 1)
#   --max-parallel M   at most M array tasks at once (--array=0-(N-1)%M)
#   --logs DIR         job output files, build-<array job>_<task>.out and
#                      index-<job>.out (default: ./slurm-logs)
#   -- SBATCH_ARGS     passed to both sbatch calls (e.g. --partition=cpu --time=4:00:00)
# The recipe, output folder, data folder and logs must be on a file system that
# every node sees.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
usage() {
  sed -n '2,21p' "$0" | sed 's/^# \{0,1\}//' >&2
  exit 1
}
fail() {
  echo "submit_build.sh: $*" >&2
  exit 1
}

workers="" recipe="" out="" binary=panconvert threads=1 max_parallel="" logs=$PWD/slurm-logs
data=${PANCONVERT_DATA:-}
extra=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --workers) workers=${2:?--workers needs a value}; shift 2 ;;
    --recipe) recipe=${2:?--recipe needs a value}; shift 2 ;;
    --out) out=${2:?--out needs a value}; shift 2 ;;
    --panconvert) binary=${2:?--panconvert needs a value}; shift 2 ;;
    --data) data=${2:?--data needs a value}; shift 2 ;;
    --threads) threads=${2:?--threads needs a value}; shift 2 ;;
    --max-parallel) max_parallel=${2:?--max-parallel needs a value}; shift 2 ;;
    --logs) logs=${2:?--logs needs a value}; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    -h | --help) usage ;;
    *) echo "submit_build.sh: unknown argument '$1'" >&2; usage ;;
  esac
done
[[ $workers =~ ^[1-9][0-9]*$ ]] || fail "--workers N (a positive integer) is required"
[[ $threads =~ ^[1-9][0-9]*$ ]] || fail "--threads '$threads' is not a positive integer"
[[ -z $max_parallel || $max_parallel =~ ^[1-9][0-9]*$ ]] ||
  fail "--max-parallel '$max_parallel' is not a positive integer"
[[ -n $recipe ]] || fail "--recipe RECIPE.json is required"
[[ -f $recipe ]] || fail "recipe '$recipe' is not a file"
[[ -n $out ]] || fail "--out DIR is required"
command -v sbatch >/dev/null || fail "sbatch not found: is this a Slurm submit host?"

if [[ $binary == */* ]]; then
  [[ -x $binary ]] || fail "panconvert binary '$binary' is not executable"
  binary=$(realpath "$binary")
else
  binary=$(command -v "$binary") || fail "panconvert binary not found on PATH (use --panconvert)"
fi
mkdir -p "$logs" "$out"
export PANCONVERT=$binary
export PANCONVERT_RECIPE PANCONVERT_OUT PANCONVERT_NUM_WORKERS=$workers PANCONVERT_THREADS=$threads
PANCONVERT_RECIPE=$(realpath "$recipe")
PANCONVERT_OUT=$(realpath "$out")
logs=$(realpath "$logs")
if [[ -n $data ]]; then
  export PANCONVERT_DATA
  PANCONVERT_DATA=$(realpath "$data")
fi

array=0-$((workers - 1))${max_parallel:+%$max_parallel}
# --parsable prints "jobid" or "jobid;cluster".
array_job=$(sbatch --parsable --export=ALL --array="$array" --cpus-per-task="$threads" \
  --output="$logs/build-%A_%a.out" "${extra[@]}" "$here/build_corpus.sbatch")
array_job=${array_job%%;*}
[[ $array_job =~ ^[0-9]+$ ]] || fail "sbatch did not return a job id for the array: '$array_job'"
if ! index_job=$(sbatch --parsable --export=ALL --dependency="afterok:$array_job" \
  --kill-on-invalid-dep=yes --output="$logs/index-%j.out" "${extra[@]}" \
  "$here/build_index.sbatch"); then
  scancel "$array_job" || true
  fail "submitting the index step failed; cancelled array job $array_job"
fi
index_job=${index_job%%;*}
echo "submit_build.sh: array job $array_job ($array, $threads CPUs each), index job $index_job" \
  "after it; logs in $logs" >&2
echo "array_job=$array_job"
echo "index_job=$index_job"
