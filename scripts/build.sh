#!/usr/bin/env bash
# Configures and builds the Release tree in ./build (MAORL_ISA=auto: x86-64-v4
# on a CPU with AVX-512, x86-64-v3 otherwise; docs/architecture.md).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"$(nproc)"
