"""The test venv holds exactly the pinned releases, and numpy is Debian's.

Every other file here compares the engine with one of these libraries; a
venv that resolved other versions would compare against something else.
"""
import importlib.metadata
import os
import pathlib

import numpy

REQUIREMENTS = pathlib.Path(os.environ["MAORL_SOURCE_DIR"]) / "tests" / "python" / "requirements.txt"


def pins():
    out = {}
    for line in REQUIREMENTS.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, version = line.split("==")
            out[name] = version
    return out


def test_every_pin_is_the_installed_release():
    found = {name: importlib.metadata.version(name).split("+")[0] for name in pins()}
    assert found == pins()


def test_numpy_is_debians():
    # The maorl module (pybind11 2.10) and python3-h5py are built for it.
    assert numpy.__file__.startswith("/usr/lib/python3/dist-packages/"), numpy.__file__


def test_maorl_module_imports_in_the_venv():
    import maorl

    env = maorl.GridWorld("v0")
    obs, _ = env.reset(seed=0)
    assert numpy.asarray(obs).shape == (3,)
