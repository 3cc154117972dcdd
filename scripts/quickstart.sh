#!/usr/bin/env bash
# Quick start: install what is missing, build, and run the main job on its
# embedded default (GridWorld-v0, seed 0, the default agent) into runs/quickstart.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
./build/harness/maorl run --out runs/quickstart "$@"
