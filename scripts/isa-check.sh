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
# On a CPU without AVX-512 the default build (./build, MAORL_ISA=auto) is
# already x86-64-v3 and scripts/test.sh has run these tests on it; a second
# tree of the same level would repeat them bit for bit. (The v4 rows cannot
# run on such a CPU: the binary refuses a level the CPU lacks.)
if [ "$level" = "x86-64-v3" ] && [ -f build/CMakeCache.txt ] &&
   grep -q '^MAORL_ISA:STRING=auto$' build/CMakeCache.txt &&
   grep -q '^MAORL_CPU_HAS_X86_64_V4:INTERNAL=$' build/CMakeCache.txt; then
  echo "isa-check: skipped: the default build is already $level (this CPU has no AVX-512), and scripts/test.sh ran its tests"
  exit 0
fi
bash scripts/install-deps.sh
cmake -S . -B "build-$level" -G Ninja -DCMAKE_BUILD_TYPE=Release -DMAORL_ISA="$level" \
  -DMAORL_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "build-$level" -j"$(nproc)"
ctest --test-dir "build-$level" --output-on-failure -j"$(nproc)" -R "Golden|Determinism|BitForBit"
