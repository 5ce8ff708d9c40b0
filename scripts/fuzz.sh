#!/usr/bin/env bash
# Fuzzes kessel's file readers (tests/fuzz) with libFuzzer: builds build-fuzz/ with clang,
# ASan and UBSan, then runs every target for SECONDS seconds (default 60) from the checked-in
# corpus. Inputs that crash land in build-fuzz/crashes/; copy a fixed one into
# tests/fuzz/corpus/<target>/ so that every CTest run replays it, named bad_* if the reader must
# refuse it (the replay checks each file's outcome).
#   scripts/fuzz.sh [SECONDS] [TARGET...]
# targets: model checkpoint measurements calibrate_config pipeline_config optimizer_input results
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(model checkpoint measurements calibrate_config pipeline_config optimizer_input results)
CC=clang CXX=clang++ cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DKESSEL_FUZZ=ON \
  -DKESSEL_MPI=OFF -DKESSEL_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build build-fuzz -j"${JOBS:-2}" $(printf -- '--target fuzz_%s ' "${targets[@]}")
mkdir -p build-fuzz/crashes
for t in "${targets[@]}"; do
  mkdir -p "build-fuzz/corpus/$t"
  cp -n tests/fuzz/corpus/"$t"/* "build-fuzz/corpus/$t/" 2>/dev/null || true
  echo "fuzzing $t for $seconds s"
  build-fuzz/tests/fuzz/fuzz_"$t" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=4096 \
    -artifact_prefix=build-fuzz/crashes/"$t"- "build-fuzz/corpus/$t"
done
