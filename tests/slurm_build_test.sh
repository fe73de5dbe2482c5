#!/usr/bin/env bash
# The corpus build as a Slurm job array on a real one-node cluster (docs/slurm.md):
#  1. synthesises the datasets of manifests/synthetic-mini.json,
#  2. builds the corpus in one process (A),
#  3. starts munged + slurmctld + slurmd on localhost (tools/slurm/local_cluster.sh),
#  4. submits a 3-task array + the dependent index step (tools/slurm/submit_build.sh)
#     into B and waits for both,
#  5. checks every array task ran as its own worker, succeeded and wrote its own
#     share of the shards (the shares add up to the plan), and that B is
#     byte-identical to A, file for file (every shard and its record, plan.json,
#     every <dataset>/index.json, corpus.json; no temporary file left),
#  6. recovery: deletes one shard of B, checks the index step fails naming it,
#     re-submits the array (exactly that one shard is rewritten, the others kept
#     untouched) and checks B is identical to A again,
#  7. stops the cluster (always, in a trap).
# Any failure, including a cluster that cannot start, fails the test with the
# reason and the logs; nothing is skipped.
#
# Usage: slurm_build_test.sh PANCONVERT_BINARY SOURCE_DIR
# Environment: SLURM_TEST_TIMEOUT (seconds from the cluster's start by which all
# jobs must have finished, 600),
# SLURM_TEST_KEEP=1 keeps the work folder.
set -euo pipefail

[[ $# -eq 2 ]] || {
  echo "usage: $0 PANCONVERT_BINARY SOURCE_DIR" >&2
  exit 2
}
panconvert=$(realpath "$1")
source_dir=$(realpath "$2")
recipe=$source_dir/manifests/synthetic-mini.json
cluster_script=$source_dir/tools/slurm/local_cluster.sh
submit_script=$source_dir/tools/slurm/submit_build.sh
wait_timeout=${SLURM_TEST_TIMEOUT:-600}
workers=3
python=/usr/bin/python3
[[ -x $python ]] || python=python3

start_time=$SECONDS
stamp() { echo "== [$((SECONDS - start_time)) s] $*"; }
fail() {
  echo "FAIL: $*" >&2
  exit 1
}

# mktemp's folder is 0700; munged needs every folder above its socket searchable.
work=$(mktemp -d "${TMPDIR:-/tmp}/panconvert-slurm.XXXXXX")
chmod 755 "$work"
cluster=$work/cluster
logs=$work/logs
cluster_started=0

show_logs() {
  local f
  for f in "$logs"/*.out; do
    [[ -f $f ]] || continue
    echo "----- $f" >&2
    tail -n 40 "$f" >&2
  done
  for f in "$cluster/log/slurmctld.log" "$cluster/log/slurmd.log"; do
    [[ -f $f ]] || continue
    echo "----- last lines of $f" >&2
    tail -n 30 "$f" >&2
  done
}

cleanup() {
  local rc=$?
  trap - EXIT
  if [[ $rc -ne 0 ]]; then
    show_logs
  fi
  if [[ $cluster_started == 1 || -d $cluster ]]; then
    "$cluster_script" stop "$cluster" || {
      echo "FAIL: stopping the cluster failed" >&2
      rc=1
    }
    local pid_file
    for pid_file in "$cluster/munge/munged.pid" "$cluster/run/slurmctld.pid" "$cluster/run/slurmd.pid"; do
      if [[ -s $pid_file ]] && kill -0 "$(cat "$pid_file")" 2>/dev/null; then
        echo "FAIL: $(basename "$pid_file" .pid) still running after stop" >&2
        rc=1
      fi
    done
  fi
  if [[ ${SLURM_TEST_KEEP:-0} == 1 || $rc -ne 0 ]]; then
    echo "work folder kept: $work" >&2
  else
    rm -rf "$work"
  fi
  stamp "done (exit $rc)"
  exit "$rc"
}
trap cleanup EXIT
trap 'fail "interrupted"' INT TERM

[[ -x $panconvert ]] || fail "panconvert binary '$1' is not executable"
[[ -f $recipe ]] || fail "recipe $recipe is missing"
"$panconvert" build --help >/dev/null 2>&1 || fail "'$panconvert build --help' fails: no build command"

# --- 1. synthetic datasets
export PANCONVERT_DATA=$work/data
read -r -a datasets < <("$python" -c \
  'import json,sys; print(" ".join(d["name"] for d in json.load(open(sys.argv[1]))["datasets"]))' \
  "$recipe") || fail "cannot read the dataset names of $recipe"
((${#datasets[@]} > 0)) || fail "$recipe names no datasets"
stamp "synthesising ${datasets[*]}"
for dataset in "${datasets[@]}"; do
  "$panconvert" synth "$dataset" --out "$PANCONVERT_DATA/$dataset" >"$work/synth-$dataset.log" 2>&1 ||
    fail "panconvert synth $dataset failed: $(tail -n 5 "$work/synth-$dataset.log")"
done

# --- 2. single-process build
stamp "single-process build into A"
a_start=$SECONDS
"$panconvert" build "$recipe" --out "$work/A" --threads 2 --progress none --json \
  >"$work/build-A.json" 2>"$work/build-A.log" ||
  fail "single-process build failed (exit $?): $(tail -n 10 "$work/build-A.log")"
stamp "A built in $((SECONDS - a_start)) s"

# Every file of a corpus folder: shards, their records, plan.json, rejects.jsonl,
# <dataset>/index.json and corpus.json (docs/shards.md) are all deterministic.
corpus_files() {
  (cd "$1" && find . -type f | sed 's|^\./||' | LC_ALL=C sort)
}
[[ -f $work/A/corpus.json ]] || fail "A has no corpus.json"
for dataset in "${datasets[@]}"; do
  [[ -f $work/A/$dataset/index.json ]] || fail "A has no $dataset/index.json"
  compgen -G "$work/A/$dataset/*.tar" >/dev/null || fail "A has no shard of $dataset"
done
shard_count=$(corpus_files "$work/A" | grep -c '\.tar$' || true)
# Fewer shards than workers would leave a worker idle and prove less.
((shard_count >= workers)) ||
  fail "the recipe gives $shard_count shards, fewer than the $workers workers"

compare_with_a() {
  local b=$1 differences=0 f
  if ! diff <(corpus_files "$work/A") <(corpus_files "$b") >"$work/filelist.diff"; then
    echo "file lists differ (< A, > $b):" >&2
    cat "$work/filelist.diff" >&2
    differences=1
  fi
  while read -r f; do
    [[ -f $b/$f ]] || continue
    if ! cmp -s "$work/A/$f" "$b/$f"; then
      echo "differs: $f ($(stat -c %s "$work/A/$f") vs $(stat -c %s "$b/$f") bytes;" \
        "first difference: $(cmp "$work/A/$f" "$b/$f" 2>&1 | head -n 1))" >&2
      differences=1
    fi
  done < <(corpus_files "$work/A")
  return $differences
}

# --- 3. the cluster
stamp "starting the one-node cluster"
cluster_started=1
"$cluster_script" start "$cluster" || fail "the Slurm cluster could not start (reason above)"
eval "$("$cluster_script" env "$cluster")"
# One deadline for everything the cluster runs, so that the test fails and stops
# the cluster itself before ctest's TIMEOUT would kill it and leave daemons behind.
deadline=$((SECONDS + wait_timeout))

terminal_state() {
  case $1 in
    COMPLETED | FAILED | CANCELLED | TIMEOUT | OUT_OF_MEMORY | NODE_FAIL | PREEMPTED | BOOT_FAIL | DEADLINE)
      return 0
      ;;
  esac
  return 1
}

# "JobId ArrayTaskId JobState ExitCode" per job record of the given jobs.
job_records() {
  local job
  for job in "$@"; do
    scontrol show job -o "$job" 2>/dev/null | tr ' ' '\n' |
      awk -F= '/^JobId=/ {if (id != "") print id, task, state, code; id=$2; task="-"}
               /^ArrayTaskId=/ {task=$2} /^JobState=/ {state=$2} /^ExitCode=/ {code=$2}
               END {if (id != "") print id, task, state, code}'
  done
}

# Waits until every record of the jobs is in a terminal state. Array tasks that
# have not started yet are one PENDING record, so "all terminal" is never early.
wait_for_jobs() {
  local records pending node ctld_pid
  while :; do
    ctld_pid=$(cat "$cluster/run/slurmctld.pid" 2>/dev/null || true)
    if [[ -z $ctld_pid ]] || ! kill -0 "$ctld_pid" 2>/dev/null; then
      fail "slurmctld is not running"
    fi
    records=$(job_records "$@")
    [[ -n $records ]] || fail "scontrol knows none of the jobs $*"
    pending=$(awk '{print $3}' <<<"$records" | while read -r s; do
      terminal_state "$s" || echo "$s"
    done)
    [[ -z $pending ]] && return 0
    node=$(sinfo -h -N -o %T | head -n 1)
    case $node in
      down* | drain* | fail*) fail "node is $node: $(scontrol show node | grep -o 'Reason=.*')" ;;
    esac
    if ((SECONDS >= deadline)); then
      squeue >&2 || true
      fail "jobs $* not finished $wait_timeout s after the cluster started: $(tr '\n' ';' <<<"$records")"
    fi
    sleep 1
  done
}

submit() {
  "$submit_script" --workers "$workers" --recipe "$recipe" --out "$work/B" \
    --panconvert "$panconvert" --threads 1 --logs "$logs" >"$work/submit.txt" ||
    fail "submit_build.sh failed"
  array_job=$(sed -n 's/^array_job=//p' "$work/submit.txt")
  index_job=$(sed -n 's/^index_job=//p' "$work/submit.txt")
  [[ -n $array_job && -n $index_job ]] || fail "submit_build.sh printed no job ids: $(cat "$work/submit.txt")"
}

check_jobs_succeeded() {
  local records tasks
  records=$(job_records "$array_job" "$index_job")
  echo "$records"
  tasks=$(awk '$2 != "-" {print $2}' <<<"$records" | LC_ALL=C sort -n | tr '\n' ' ')
  [[ $tasks == "0 1 2 " ]] || fail "array tasks were '$tasks', expected 0 1 2"
  awk '$3 != "COMPLETED" || $4 != "0:0" {bad=1} END {exit bad}' <<<"$records" ||
    fail "a job did not complete with exit code 0: $(tr '\n' ';' <<<"$records")"
  local i
  for ((i = 0; i < workers; i++)); do
    grep -q "worker $i of $workers" "$logs/build-${array_job}_$i.out" ||
      fail "array task $i did not run as worker $i of $workers (see $logs/build-${array_job}_$i.out)"
  done
}

# The array really split the work: from each task's --json summary (the last
# document of its output file), the workers wrote disjoint shares that add up to
# the plan; a worker that ignored --worker-index would still give B == A. Usage:
# check_split EXPECTED_WRITTEN_TOTAL (the number of shards the array had to write).
check_split() {
  "$python" - "$logs" "$array_job" "$workers" "$shard_count" "$1" <<'PY' || fail "the array did not split the work"
import json, sys
logs, job, workers, planned, expected = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
written_total = 0
kept_total = 0
for i in range(workers):
    path = f"{logs}/build-{job}_{i}.out"
    lines = open(path).read().splitlines()
    starts = [n for n, line in enumerate(lines) if line == "{"]
    if not starts:
        sys.exit(f"{path}: no --json summary")
    summary = json.loads("\n".join(lines[starts[-1]:]))
    if summary.get("step") != "worker" or summary.get("worker_index") != i or summary.get("num_workers") != workers:
        sys.exit(f"{path}: summary says step {summary.get('step')}, worker {summary.get('worker_index')} of {summary.get('num_workers')}")
    if summary.get("shards") != planned:
        sys.exit(f"{path}: worker {i} planned {summary.get('shards')} shards, the one-process build {planned}")
    written = sum(d["shards_written"] for d in summary["datasets"])
    kept = sum(d["shards_kept"] for d in summary["datasets"])
    print(f"worker {i}: wrote {written} shards, kept {kept}")
    if expected == planned and written == 0:
        sys.exit(f"{path}: worker {i} wrote no shard")
    written_total += written
    kept_total += kept
if written_total != expected or written_total + kept_total != planned:
    sys.exit(f"workers wrote {written_total} and kept {kept_total} shards; expected to write {expected} of {planned}")
PY
}

# --- 4./5. the job array
stamp "submitting $workers array tasks + the index step"
b_start=$SECONDS
submit
wait_for_jobs "$array_job" "$index_job"
stamp "array job $array_job and index job $index_job finished in $((SECONDS - b_start)) s"
check_jobs_succeeded
check_split "$shard_count"
compare_with_a "$work/B" || fail "the job-array build B differs from the single-process build A"
stamp "B is byte-identical to A: $(corpus_files "$work/A" | wc -l) files, $shard_count shards"

# --- 6. recovery after a lost shard
lost=$(corpus_files "$work/B" | grep '\.tar$' | sed -n 2p)
kept=$(corpus_files "$work/B" | grep '\.tar$' | grep -vxF "$lost" | head -n 1)
kept_stamp=$(stat -c '%i %y' "$work/B/$kept")
rm "$work/B/$lost"
stamp "removed $lost; the index step must refuse"
set +e
"$panconvert" build "$recipe" --out "$work/B" --index --progress none >"$work/index-missing.out" 2>&1
index_rc=$?
set -e
[[ $index_rc == 3 ]] || fail "--index with $lost missing exited $index_rc, expected 3: $(tail -n 5 "$work/index-missing.out")"
grep -qF "$(basename "$lost" .tar)" "$work/index-missing.out" ||
  fail "--index did not name the missing shard $lost: $(tail -n 5 "$work/index-missing.out")"
stamp "re-submitting the array to rebuild it"
submit
wait_for_jobs "$array_job" "$index_job"
check_jobs_succeeded
check_split 1
[[ $(stat -c '%i %y' "$work/B/$kept") == "$kept_stamp" ]] ||
  fail "resuming rewrote $kept, a shard that was already published"
compare_with_a "$work/B" || fail "after the re-run B differs from A"
stamp "rebuilt $lost; B is byte-identical to A again"
