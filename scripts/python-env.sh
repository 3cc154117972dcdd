#!/usr/bin/env bash
# Creates .venv, the virtual environment the field-library tests run in
# (tests/python/field), once: from Debian's /usr/bin/python3 with its site
# packages (the maorl module, numpy, h5py and pytest stay Debian's) plus the
# pins of tests/python/requirements.txt. Reused while the pins are unchanged;
# a changed requirements file or a broken venv makes it anew.
set -euo pipefail
cd "$(dirname "$0")/.."
requirements=tests/python/requirements.txt
venv=.venv
stamp="$venv/maorl-requirements.sha256"
want="$(sha256sum "$requirements" | cut -d' ' -f1)"
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] &&
   "$venv/bin/python" -c 'import torch, gymnasium, minari, minigrid, rliable, d3rlpy' 2>/dev/null; then
  exit 0
fi
echo "maorl: creating $venv (tests/python/requirements.txt; a few minutes, once)" >&2
rm -rf "$venv"
/usr/bin/python3 -m venv --system-site-packages "$venv"
# -q and no progress bar: CI logs stay short; a failure still prints pip's error.
"$venv/bin/python" -m pip install -q --progress-bar off --disable-pip-version-check -r "$requirements" 2>&1 |
  grep -v "^WARNING: Location" >&2 || true
# rliable imports the old gym, which prints a deprecation banner: shown only on failure.
if ! check="$("$venv/bin/python" -c 'import torch, gymnasium, minari, minigrid, rliable, d3rlpy' 2>&1)"; then
  echo "$check" >&2
  echo "maorl: $venv: the pinned packages did not install (see pip's message above)" >&2
  exit 1
fi
echo "$want" > "$stamp"
