#!/usr/bin/env bash
# Runs one field-library test file under the test venv (tests/CMakeLists.txt).
set -euo pipefail
venv="$1"
test_file="$2"
if [ ! -x "$venv/bin/python" ]; then
  echo "no test venv at $venv: scripts/test.sh makes it (scripts/python-env.sh)" >&2
  exit 1
fi
exec "$venv/bin/python" -m pytest -q -p no:cacheprovider "$test_file"
