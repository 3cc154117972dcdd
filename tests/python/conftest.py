# Shared fixtures of the Python tests (run by ctest with PYTHONPATH=build/python
# and MAORL_BIN set, or by hand: PYTHONPATH=build/python /usr/bin/python3 -m pytest tests/python).
import os
import pathlib
import subprocess

import numpy as np
import pytest

SOURCE_DIR = pathlib.Path(__file__).resolve().parents[2]
MAP_FILE = SOURCE_DIR / "docs" / "figures" / "room.txt"


def maorl_binary():
    path = os.environ.get("MAORL_BIN") or str(SOURCE_DIR / "build" / "harness" / "maorl")
    if not os.path.exists(path):
        pytest.skip("the maorl binary is not built (%s)" % path)
    return path


def cli(*args, check=True):
    """Runs the maorl binary; returns the CompletedProcess (text)."""
    result = subprocess.run([maorl_binary(), *map(str, args)], capture_output=True, text=True)
    if check and result.returncode != 0:
        raise AssertionError("maorl %s failed (%d): %s" % (" ".join(map(str, args)), result.returncode, result.stderr))
    return result


def cli_values(stdout):
    """key=value lines of a command's stdout as a dict of strings."""
    return dict(line.split("=", 1) for line in stdout.splitlines() if "=" in line)


def write_rows_csv(path, rows, rewards=None):
    """A dataset-format CSV of (N, 7) rows; floats printed so that they read back as the same float32."""
    rows = np.asarray(rows, dtype=np.float32)
    rewards = np.zeros(len(rows), np.float32) if rewards is None else np.asarray(rewards, np.float32)

    def f(v):
        return format(float(v), ".9g")

    with open(path, "w") as out:
        out.write("s0,s1,s2,a,r,ns0,ns1,ns2,done\n")
        for row, r in zip(rows, rewards):
            out.write(",".join([f(row[0]), f(row[1]), f(row[2]), str(int(row[3])), f(r), f(row[4]), f(row[5]), f(row[6]), "0"]) + "\n")


@pytest.fixture
def maorl_cli():
    return cli
