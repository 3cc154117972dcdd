#!/usr/bin/env python3
"""Reads maorl's Minari exports with h5py (python3-h5py) and checks the layout
of Minari's dataset standard (0.4.x, docs/dataset_format.md "Minari files"):
root attributes, one episode_<i> group per episode with observations (T+1),
actions, rewards, terminations and truncations (bool), and that the exhaustive
export holds exactly the rows of the CSV export.

usage: test_harness_minari_h5py.py MAORL_BINARY
Exits 77 (CTest: skipped) when h5py or numpy is missing."""
import json
import os
import re
import subprocess
import sys
import tempfile

try:
    import h5py
    import numpy as np
except ImportError as missing:
    print(f"skipped: {missing} (apt-get install python3-h5py)")
    sys.exit(77)

MAORL = sys.argv[1]
ID_RE = re.compile(r"(?:(?P<environment>[\w]+?))?(?:-(?P<dataset>[\w:.-]+?))(?:-v(?P<version>\d+))?$")
failures = []


def check(condition, what):
    if not condition:
        failures.append(what)


def maorl(*args):
    subprocess.run([MAORL, *args], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def check_layout(path, step_actions):
    with h5py.File(path, "r") as f:
        attrs = f.attrs
        for key in ("dataset_id", "total_episodes", "total_steps", "env_spec", "observation_space",
                    "action_space", "minari_version", "algorithm_name", "author"):
            check(key in attrs, f"{path}: root attribute {key} missing")
        check(isinstance(attrs["dataset_id"], str) and ID_RE.fullmatch(attrs["dataset_id"]) is not None,
              f"{path}: dataset_id {attrs['dataset_id']!r} is not (env_name-)dataset_name-v(version)")
        check(isinstance(attrs["total_episodes"].item(), int), f"{path}: total_episodes is not an integer")
        check(isinstance(attrs["minari_version"], str), f"{path}: minari_version is not a string")
        spec = json.loads(attrs["env_spec"])
        check("additional_wrappers" in spec and "id" in spec, f"{path}: env_spec lacks id/additional_wrappers")
        obs_space = json.loads(attrs["observation_space"])
        check(obs_space == {"type": "Box", "dtype": "float32", "shape": [3], "low": [-10.0, -10.0, -1.0],
                            "high": [10.0, 10.0, 2.0]}, f"{path}: observation_space {obs_space}")
        action_space = json.loads(attrs["action_space"])
        check(action_space == {"type": "Discrete", "dtype": "int64", "start": 0, "n": 3},
              f"{path}: action_space {action_space}")
        check(int(attrs["maorl_step_actions"]) == step_actions, f"{path}: maorl_step_actions")
        episodes = int(attrs["total_episodes"])
        groups = sorted(k for k in f.keys() if k.startswith("episode_"))
        check(len(groups) == episodes, f"{path}: {len(groups)} episode groups, total_episodes {episodes}")
        steps = 0
        rows = []
        for i in range(episodes):
            g = f[f"episode_{i}"]
            t = g["actions"].shape[0]
            steps += t
            check(int(g.attrs["id"]) == i and int(g.attrs["total_steps"]) == t, f"{path}: episode_{i} attributes")
            check(g["observations"].shape == (t + 1, 3) and g["observations"].dtype == np.float32,
                  f"{path}: episode_{i}/observations {g['observations'].shape} {g['observations'].dtype}")
            check(g["actions"].shape == (t,) and np.issubdtype(g["actions"].dtype, np.integer),
                  f"{path}: episode_{i}/actions")
            check(g["rewards"].shape == (t,) and g["rewards"].dtype == np.float64, f"{path}: episode_{i}/rewards")
            for name in ("terminations", "truncations"):
                check(g[name].dtype == np.bool_ and g[name].shape == (t,), f"{path}: episode_{i}/{name} {g[name].dtype}")
            term = g["terminations"][...]
            trunc = g["truncations"][...]
            check(not term[:-1].any() and not trunc[:-1].any(), f"{path}: episode_{i} ends before its last step")
            actions = g["actions"][...]
            check(((actions >= 0) & (actions <= 2)).all(), f"{path}: episode_{i} has an action outside Discrete(3)")
            obs = g["observations"][...]
            if step_actions > 1:  # one row per episode: s, a, r, s', done
                rows.append([*obs[0], actions[0], g["rewards"][0], *obs[1], float(term[0])])
        check(steps == int(attrs["total_steps"]), f"{path}: total_steps {attrs['total_steps']} != {steps}")
        return np.array(rows, dtype=np.float64)


with tempfile.TemporaryDirectory() as tmp:
    maorl("dataset", "export", "--n-step", "2", "--exclude-lava-neighbours", "--out", f"{tmp}/x.csv")
    maorl("dataset", "export", "--n-step", "2", "--exclude-lava-neighbours", "--format", "minari", "--out", f"{tmp}/x")
    rows = check_layout(f"{tmp}/x/data/main_data.hdf5", 2)
    csv = np.loadtxt(f"{tmp}/x.csv", delimiter=",", skiprows=1, dtype=np.float64)
    # The CSV's floats are read back exactly (shortest round-trip text), the
    # HDF5 reward is the same float32 widened: the two agree exactly.
    csv_rewards = csv[:, 4].astype(np.float32).astype(np.float64)
    check(rows.shape == csv.shape, f"exhaustive export: {rows.shape} rows vs CSV {csv.shape}")
    if rows.shape == csv.shape:
        check(np.array_equal(rows[:, [0, 1, 2, 3, 5, 6, 7, 8]], csv[:, [0, 1, 2, 3, 5, 6, 7, 8]]),
              "exhaustive export: states/actions/done differ from the CSV")
        check(np.array_equal(rows[:, 4], csv_rewards), "exhaustive export: rewards differ from the CSV")
    for policy in ("random", "medium", "expert"):
        maorl("dataset", "collect", "--policy", policy, "--episodes", "3", "--seed", "1", "--format", "minari",
              "--out", f"{tmp}/{policy}")
        check_layout(f"{tmp}/{policy}/data/main_data.hdf5", 1)
    with h5py.File(f"{tmp}/expert/data/main_data.hdf5", "r") as f:
        for i in range(3):
            g = f[f"episode_{i}"]
            check(bool(g["terminations"][-1]) and g["rewards"][-1] > 0, f"expert episode_{i} does not end on the goal")

if failures:
    for failure in failures:
        print("FAIL:", failure)
    sys.exit(1)
print("Minari layout checks passed (exhaustive export and random/medium/expert collections)")
