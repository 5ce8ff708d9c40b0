#!/usr/bin/env bash
# Builds svZeroDSolver's command-line solver (the peer the benchmarks time) from a checkout of
# its repository, offline: its CMake fetches Eigen, nlohmann_json and pybind11 at configure
# time, so the solver's sources are compiled directly against Debian's libeigen3-dev and
# nlohmann-json3-dev, with CMake's Release flags (-O3 -DNDEBUG).
#   scripts/build_peer.sh PEER_CHECKOUT [OUTPUT]   (OUTPUT: build/peer/svzerodsolver)
set -euo pipefail
src=${1:?usage: scripts/build_peer.sh PEER_CHECKOUT [OUTPUT]}
out=${2:-build/peer/svzerodsolver}
for d in src/algebra src/model src/solve applications; do
  [ -d "$src/$d" ] || { echo "build_peer.sh: $src has no $d (not an svZeroDSolver checkout)" >&2; exit 2; }
done
[ -f /usr/include/eigen3/Eigen/Dense ] || { echo "build_peer.sh: install libeigen3-dev" >&2; exit 2; }
[ -f /usr/include/nlohmann/json.hpp ] || { echo "build_peer.sh: install nlohmann-json3-dev" >&2; exit 2; }
mkdir -p "$(dirname "$out")"
g++ -std=c++17 -O3 -DNDEBUG -w -I/usr/include/eigen3 -I"$src/src/algebra" -I"$src/src/model" \
  -I"$src/src/solve" "$src"/src/algebra/*.cpp "$src"/src/model/*.cpp "$src"/src/solve/*.cpp \
  "$src/applications/svzerodsolver.cpp" -o "$out"
echo "$out (svZeroDSolver $(git -C "$src" rev-parse --short HEAD 2>/dev/null || echo 'checkout'))"
