#!/usr/bin/env bash
# Builds and runs the whole test suite (installs what is missing first, and
# makes the field-library test venv .venv once: scripts/python-env.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
bash scripts/python-env.sh
ctest --test-dir build --output-on-failure -j"$(nproc)"
