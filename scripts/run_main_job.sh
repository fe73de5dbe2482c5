#!/usr/bin/env bash
# Installs the dependencies (idempotent), builds panconvert (Release) and runs the
# main job on its embedded default: a synthetic scene rendered by the ray caster,
# converted by the core kernels and checked against exact ground truth.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DPANCONVERT_TESTS=OFF >/dev/null
cmake --build build -j2 --target panconvert
out=${PANCONVERT_DEMO_OUT:-build/demo}
build/tools/panconvert demo --out "$out"
echo "pictures: $out/img0.png $out/img1.png $out/flow.png"
