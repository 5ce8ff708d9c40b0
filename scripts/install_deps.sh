#!/usr/bin/env bash
# Installs kessel's build and test dependencies from Debian 12 packages, only if missing.
set -euo pipefail
pkgs=(build-essential cmake libeigen3-dev libboost-random-dev nlohmann-json3-dev libhdf5-dev
      doctest-dev libsuitesparse-dev python3-xarray python3-h5netcdf python3-numpy
      python3-h5py-serial python3-matplotlib chromium libopenmpi-dev openmpi-bin clang libclang-rt-14-dev)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing: ${missing[*]}"
  sudo_cmd=""
  [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
  $sudo_cmd apt-get update -q
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -q "${missing[@]}"
fi
