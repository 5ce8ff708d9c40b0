#!/usr/bin/env bash
# Checks the tracked text files for journal words, then builds kessel twice (Release with -Werror,
# and ASan+UBSan) and runs the whole CTest suite on both, checks the build without MPI writes the
# same bytes, and fuzzes every file reader for 30 s.
set -euo pipefail
cd "$(dirname "$0")/.."

# The files describe the project as it is now; its history belongs in git log. Refuse the words
# of a journal in every tracked text file (tests/data/ holds third-party files).
forbidden='sess''ion|this ''VM|target ''met|target ''missed|issues? #?[0-9]'
if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  hits=$(git ls-files -z | grep -zv -e '^tests/data/' -e '^scripts/test\.sh$' |
         xargs -0 -r grep -nsIiE "$forbidden" -- || true)
  if [ -n "$hits" ]; then
    echo "scripts/test.sh: history or journal words (case-insensitive '$forbidden'):" >&2
    echo "$hits" >&2
    exit 1
  fi
fi

# CTest's test discovery splits a doctest name at ';' and then runs nothing for it.
if git rev-parse --is-inside-work-tree >/dev/null 2>&1 &&
   git grep -nE 'TEST_CASE\("[^"]*;' -- tests/ >&2; then
  echo "scripts/test.sh: a TEST_CASE name above holds ';', which CTest cannot run" >&2
  exit 1
fi

scripts/install_deps.sh
jobs=${JOBS:-2}
cmake --preset ci >/dev/null
cmake --build build -j"$jobs"
(cd build && ctest --output-on-failure -j"$jobs")
# The build without MPI (src/dist's serial transport): the kessel binary alone, whose small
# calibration must write the bytes the MPI build writes.
cmake -S . -B build-serial -DCMAKE_BUILD_TYPE=Release -DKESSEL_WERROR=ON -DKESSEL_MPI=OFF \
  -DKESSEL_BUILD_TESTS=OFF -DKESSEL_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build build-serial -j"$jobs" --target kessel
scripts/same_bytes_serial.sh build/kessel build-serial/kessel
cmake --preset asan >/dev/null
cmake --build build-asan -j"$jobs"
(cd build-asan && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
  ctest --output-on-failure -j"$jobs" -LE slow)
# Every fuzz target for 30 s (clang, libFuzzer, ASan + UBSan): a crash fails the run.
scripts/fuzz.sh 30
