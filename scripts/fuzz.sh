#!/usr/bin/env bash
# Fuzzes kessel's file readers (tests/fuzz) with libFuzzer: builds build-fuzz/ with clang,
# ASan and UBSan, then runs every target for SECONDS seconds (default 60) from the checked-in
# corpus. Inputs that crash land in build-fuzz/crashes/; copy a fixed one into
# tests/fuzz/corpus/<target>/ so that every CTest run replays it, named bad_* if the reader must
# refuse it (the replay checks each file's outcome). Prints a table and one JSON line at the end;
# exits 1 if any target crashed.
#   [FUZZ_PARALLEL=P] [FUZZ_TIMEOUT=S] [FUZZ_CPU=1] scripts/fuzz.sh [SECONDS] [TARGET...]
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
rm -rf build-fuzz/crashes build-fuzz/logs  # this run's
mkdir -p build-fuzz/crashes build-fuzz/logs
# FUZZ_PARALLEL targets at a time (default 1); each target's libFuzzer log in build-fuzz/logs/.
# FUZZ_CPU=1: SECONDS of CPU time per target instead of wall time (runs of at most 600 s wall, the
# corpus carried from one to the next, until the target's CPU time reaches SECONDS), for long
# campaigns on a machine that does other work meanwhile.
run_target() {  # target, wall seconds, log
  build-fuzz/tests/fuzz/fuzz_"$1" -max_total_time="$2" -timeout="${FUZZ_TIMEOUT:-10}" -rss_limit_mb=4096 \
    -artifact_prefix=build-fuzz/crashes/"$1"- "build-fuzz/corpus/$1" > "$3" 2>&1
}
fuzz_one() {
  local t=$1
  mkdir -p "build-fuzz/corpus/$t"
  cp -n tests/fuzz/corpus/"$t"/* "build-fuzz/corpus/$t/" 2>/dev/null || true
  echo "fuzzing $t for $seconds s${FUZZ_CPU:+ of CPU time}"
  if [ -z "${FUZZ_CPU:-}" ]; then run_target "$t" "$seconds" "build-fuzz/logs/$t.log"; return; fi
  local used=0 runs=0 chunk=0 cpu
  while [ "$used" -lt "$seconds" ]; do
    chunk=$((chunk + 1))
    local TIMEFORMAT='%U %S' status=0 wall=$((seconds - used < 600 ? seconds - used : 600))
    { time run_target "$t" "$wall" "build-fuzz/logs/$t.$chunk.log" || status=$?; } 2> "build-fuzz/logs/$t.time"
    [ "$status" -eq 0 ] || { cat "build-fuzz/logs/$t.$chunk.log" > "build-fuzz/logs/$t.log"; return 1; }
    cpu=$(awk '{printf "%d", $1 + $2}' "build-fuzz/logs/$t.time")
    used=$((used + cpu))
    runs=$((runs + $(grep -oE 'Done [0-9]+ runs' "build-fuzz/logs/$t.$chunk.log" | grep -oE '[0-9]+' || echo 0)))
  done
  echo "Done $runs runs in $used s of CPU time ($chunk runs of libFuzzer)" > "build-fuzz/logs/$t.log"
}
status=0
pids=()
for t in "${targets[@]}"; do
  fuzz_one "$t" &
  pids+=($!)
  if [ ${#pids[@]} -ge "${FUZZ_PARALLEL:-1}" ]; then wait "${pids[0]}" || status=1; pids=("${pids[@]:1}"); fi
done
for p in "${pids[@]}"; do wait "$p" || status=1; done

# The table, then one JSON object: runs, speed, corpus and crashes per target.
printf '%-18s %8s %12s %9s %8s %8s\n' target seconds runs exec/s corpus crashes
json="{\"seconds_per_target\": $seconds, \"targets\": {"
sep=""
for t in "${targets[@]}"; do
  log=build-fuzz/logs/$t.log
  runs=$(grep -oE 'Done [0-9]+ runs' "$log" | grep -oE '[0-9]+' || echo 0)
  crashes=$(ls build-fuzz/crashes/ 2>/dev/null | grep -c "^$t-" || true)
  corpus=$(ls "build-fuzz/corpus/$t" | wc -l)
  rate=$(( runs / (seconds > 0 ? seconds : 1) ))
  printf '%-18s %8s %12s %9s %8s %8s\n' "$t" "$seconds" "$runs" "$rate" "$corpus" "$crashes"
  json+="$sep\"$t\": {\"runs\": $runs, \"exec_per_s\": $rate, \"corpus\": $corpus, \"crashes\": $crashes}"
  sep=", "
  if [ "$crashes" -gt 0 ] || ! grep -q 'Done [0-9]* runs' "$log"; then
    status=1
    tail -40 "$log" >&2
  fi
done
echo "$json}}"
exit $status
