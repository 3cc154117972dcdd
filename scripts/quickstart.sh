#!/usr/bin/env bash
# Quick start: install what is missing, build, and run the main job on its
# embedded default (GridWorld-v0, gradalign, seed 0) into runs/quickstart
# (runs/quickstart-2, -3, ... on later calls: a run folder is never reused).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
out=runs/quickstart
n=2
while [ -e "$out" ]; do out="runs/quickstart-$n"; n=$((n + 1)); done
./build/harness/maorl run --out "$out" "$@"
