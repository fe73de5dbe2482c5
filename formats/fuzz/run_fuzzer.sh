#!/bin/sh
# Smoke run of one libFuzzer harness (ctest label "fuzz"); see docs/fuzzing.md.
# usage: run_fuzzer.sh FUZZER NAME SECONDS SOURCE_DIR WORK_CORPUS_DIR [SEED_DIR]
# Seeds: the committed synthetic corpus SEED_DIR (default
# formats/fuzz/corpus/NAME) plus, when
# ../shared/realdata exists beside the source tree, the real samples of the
# matching kinds (copied to a temporary seed folder; never into the repo).
set -eu
fuzzer=$1
name=$2
seconds=$3
source_dir=$4
work=$5
committed=${6:-$source_dir/formats/fuzz/corpus/$name}
seeds=$work.seeds
mkdir -p "$work" "$seeds"
realdata="$source_dir/../shared/realdata"
case "$name" in
  flo) patterns='*.flo' ;;
  pfm) patterns='*.pfm' ;;
  npy) patterns='*.npy' ;;
  image) patterns='*.png *.ppm *.jpg' ;;
  png16) patterns='flow_gt.png 000046_10.png' ;;
  sintel) patterns='*.dpt *.cam' ;;
  camera_text) patterns='calib.txt pose_left.txt' ;;
  hypersim_csv) patterns='*.csv' ;;
  hdf5) patterns='*.hdf5 *.h5' ;;
  exr) patterns='*.exr' ;;
  colmap_model) patterns='cameras.txt images.txt points3D.txt *.bin' ;;
  *) patterns='' ;;
esac
if [ -d "$realdata" ] && [ -n "$patterns" ]; then
  for pattern in $patterns; do
    # Real samples up to 4 MiB; the fuzzer's -max_len keeps mutations short.
    find "$realdata" -name "$pattern" -size -4096k -type f 2>/dev/null |
      while read -r file; do
        cp "$file" "$seeds/$(echo "$file" | tr '/' '_')"
      done
  done
fi
limits="-malloc_limit_mb=1024 -rss_limit_mb=2560"
if [ "$name" = hdf5 ]; then
  # libhdf5 (uninstrumented, not ours) sizes metadata-cache buffers from the
  # file and relies on malloc returning NULL for absurd requests, which it then
  # reports as an error. Let the allocator do that instead of aborting; our
  # reader bounds its own buffer explicitly (hdf5_dataset.cc).
  # Appended last: in ASAN_OPTIONS the last setting of a flag wins, and the
  # test command exports detect_leaks=1 for everything else.
  ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}allocator_may_return_null=1:detect_leaks=0"
  export ASAN_OPTIONS
  # It also leaks on some error paths (LeakSanitizer reports inside libhdf5).
  # A fixed seed and run count: libhdf5 itself crashes on some mutated files
  # (docs/fuzzing.md, Known limits), so a random walk would fail CI on
  # whichever of them it happened to reach; this walk is the same on every
  # run and fails only when our reader's behaviour on it changes.
  limits="-malloc_limit_mb=0 -rss_limit_mb=0 -detect_leaks=0 -seed=1 -runs=5000"
fi
# shellcheck disable=SC2086
exec "$fuzzer" -max_total_time="$seconds" $limits \
  -timeout=20 -max_len=65536 -print_final_stats=1 \
  "$work" "$seeds" "$committed"
