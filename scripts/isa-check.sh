#!/usr/bin/env bash
# Builds the tree for a second pinned instruction-set level (default
# x86-64-v3) in ./build-<level> and runs the tests whose results depend on it:
# the golden state hashes pinned for that level, the determinism tests and
# the kernels checked bit for bit against the Eigen expressions they replace
# (their packet width and multiply-add follow the level; D79).
# The default build follows the configuring CPU (MAORL_ISA=auto), so without
# this the other level's golden rows, and GCC's uninitialised-variable
# warnings that the AVX-512 build must switch off, would go untested.
set -euo pipefail
cd "$(dirname "$0")/.."
level="${1:-x86-64-v3}"
bash scripts/install-deps.sh
cmake -S . -B "build-$level" -G Ninja -DCMAKE_BUILD_TYPE=Release -DMAORL_ISA="$level" \
  -DMAORL_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "build-$level" -j"$(nproc)"
ctest --test-dir "build-$level" --output-on-failure -j"$(nproc)" -R "Golden|Determinism|BitForBit"
