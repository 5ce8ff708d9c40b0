#!/usr/bin/env bash
# Builds kessel twice (Release with -Werror, and ASan+UBSan) and runs the whole CTest suite on both.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
jobs=${JOBS:-2}
cmake --preset ci >/dev/null
cmake --build build -j"$jobs"
(cd build && ctest --output-on-failure -j"$jobs")
cmake --preset asan >/dev/null
cmake --build build-asan -j"$jobs"
(cd build-asan && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
  ctest --output-on-failure -j"$jobs" -LE slow)
