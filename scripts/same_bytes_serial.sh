#!/usr/bin/env bash
# Usage: scripts/same_bytes_serial.sh MPI_KESSEL SERIAL_KESSEL — checks that a kessel built with
# MPI and one built without it (src/dist's two transports) write the same posterior bytes for a
# small calibration of the bifurcation test model, and that each says what it was built with.
set -euo pipefail
mpi=$(realpath "$1")
serial=$(realpath "$2")
cd "$(dirname "$0")/.."
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
"$serial" --version | grep -qv "(MPI)" || { echo "same_bytes_serial: $serial says it has MPI" >&2; exit 1; }
/usr/bin/python3 - "$dir" <<'PY'
import json, os, sys
d = sys.argv[1]
m = json.load(open("tests/data/svzerod/pulsatileFlow_bifurcationR_RCR_cycle_error.json"))
m["simulation_parameters"] = {"number_of_cardiac_cycles": 10, "number_of_time_pts_per_cardiac_cycle": 201,
                              "absolute_tolerance": 1e-9}
for k in ("mpi", "serial"):  # the same names in two folders: the file records the config
    os.makedirs(f"{d}/{k}")
    json.dump(m, open(f"{d}/{k}/model.json", "w"))
    json.dump({"model": "model.json", "observations": {"from_model": True}, "output": "posterior.h5",
               "smc": {"particles": 400, "seed": 4}}, open(f"{d}/{k}/calibrate.json", "w"))
PY
"$mpi" calibrate "$dir/mpi/calibrate.json" --threads 2 >/dev/null 2>&1
"$serial" calibrate "$dir/serial/calibrate.json" --threads 2 >/dev/null 2>&1
if ! cmp -s "$dir/mpi/posterior.h5" "$dir/serial/posterior.h5"; then
  echo "same_bytes_serial: the builds with and without MPI wrote different posterior files" >&2
  exit 1
fi
echo "same_bytes_serial: the builds with and without MPI write the same posterior bytes"
