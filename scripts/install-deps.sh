#!/usr/bin/env bash
# Installs the Debian packages the build needs, only those that are missing.
# Idempotent: a second run installs nothing and does not touch the network.
set -euo pipefail

packages=(g++ cmake ninja-build pkg-config libeigen3-dev libsuitesparse-dev libtomlplusplus-dev
          libxxhash-dev libgtest-dev libbenchmark-dev nlohmann-json3-dev librsvg2-bin
          libhdf5-dev python3-h5py
          pybind11-dev python3-dev python3-numpy python3-pytest python3-venv)
missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
echo "maorl: installing missing packages: ${missing[*]}" >&2
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
