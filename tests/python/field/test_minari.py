"""The engine's Minari files against Minari 0.5.3 itself, both ways.

1. `maorl dataset collect/export --format minari` folders load with
   minari.load_dataset from a local datasets path (MINARI_DATASETS_PATH, one
   folder per dataset id). What Minari hands back is checked against the
   engine, not against the file: behaviour episodes are replayed in the
   native maorl.GridWorld from their first observation with their actions,
   which must give every later observation, reward, termination and
   truncation; the exhaustive export must equal maorl.dataset() row for row.
2. A dataset written by Minari's own writer (minari.create_dataset_from_buffers,
   the storage call minari.DataCollector ends in) from episodes of the
   Gymnasium env reads back through `maorl dataset import` to the same rows.
   DataCollector itself needs jax (the `minari[create]` extra), which the test
   venv does not hold, so it is not called here.
"""
import csv
import os
import pathlib
import subprocess

import gymnasium
import minari
import numpy as np
import pytest
from minari.data_collector import EpisodeBuffer

import maorl
import maorl.gym

MAORL = os.environ["MAORL_BIN"]
MAP_FILE = pathlib.Path(os.environ["MAORL_SOURCE_DIR"]) / "docs" / "figures" / "room.txt"


def cli(*args):
    result = subprocess.run([MAORL, *map(str, args)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return result


@pytest.fixture
def datasets(tmp_path, monkeypatch):
    root = tmp_path / "minari"
    root.mkdir()
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def replay(native, episode, max_steps):
    """The episode's steps as the native env gives them from its first observation and its actions."""
    x, y, d = (int(round(v)) for v in episode.observations[0] + np.array([10, 10, 1]))
    native.reset(options={"pose": (x, y, d)})
    obs, rewards, terms, truncs = [episode.observations[0]], [], [], []
    for a in episode.actions:
        o, r, te, tr, _ = native.step(int(a))
        obs.append(o), rewards.append(r), terms.append(te), truncs.append(tr)
    return np.array(obs), np.array(rewards), np.array(terms), np.array(truncs)


@pytest.mark.parametrize("layout,policy,max_steps", [("v0", "medium", 1764), ("v1", "random", 60),
                                                     (str(MAP_FILE), "expert", 1764)])
def test_collected_episodes_load_with_minari_and_replay_in_the_engine(datasets, layout, policy, max_steps):
    dataset_id = "gridworld-%s-v0" % policy
    out = cli("dataset", "collect", "--env", layout, "--policy", policy, "--episodes", 6, "--seed", 2,
              "--max-steps", max_steps, "--format", "minari", "--out", datasets / dataset_id)
    data = minari.load_dataset(dataset_id)
    assert data.total_episodes == 6
    assert "wrote 6 episodes, %d steps" % data.total_steps in out.stderr + out.stdout
    assert data.observation_space == maorl.gym.GridWorldEnv().observation_space
    assert data.action_space == gymnasium.spaces.Discrete(3)
    native = maorl.GridWorld(layout, max_steps=max_steps)
    ends = set()
    for episode in data.iterate_episodes():
        assert episode.observations.dtype == np.float32 and episode.actions.dtype == np.int64
        obs, rewards, terms, truncs = replay(native, episode, max_steps)
        assert np.array_equal(episode.observations, obs)
        assert np.array_equal(episode.rewards, rewards)
        assert np.array_equal(episode.terminations, terms) and np.array_equal(episode.truncations, truncs)
        ends.add("terminated" if terms[-1] else "truncated" if truncs[-1] else "neither")
    assert "neither" not in ends
    if policy == "random":
        assert "truncated" in ends  # 60 steps are too few for a random walk to the goal
    # Minari rebuilds the environment from the recorded spec through maorl.gym.
    env = data.recover_environment()
    assert env.unwrapped.layout == native.layout and env.unwrapped.max_steps == max_steps


def test_exhaustive_export_loads_with_minari_row_for_row(datasets):
    cli("dataset", "export", "--env", MAP_FILE, "--n-step", 2, "--format", "minari",
        "--out", datasets / "gridworld-room-exhaustive-v0")
    data = minari.load_dataset("gridworld-room-exhaustive-v0")
    rows = maorl.dataset(str(MAP_FILE), n_step=2)
    assert data.total_episodes == len(rows["a"]) == data.total_steps
    episodes = list(data.iterate_episodes())
    assert np.array_equal(np.stack([e.observations[0] for e in episodes]), rows["s"])
    assert np.array_equal(np.stack([e.observations[1] for e in episodes]), rows["ns"])
    assert np.array_equal(np.concatenate([e.actions for e in episodes]), rows["a"])
    assert np.array_equal(np.concatenate([e.rewards for e in episodes]), rows["r"].astype(np.float64))
    assert np.array_equal(np.concatenate([e.terminations for e in episodes]), rows["done"])
    assert np.array_equal(np.concatenate([e.truncations for e in episodes]), ~rows["done"])


def gym_episodes(env_id, seed, episodes, **kwargs):
    """Episodes of the Gymnasium env under a seeded random policy, as Minari's EpisodeBuffers."""
    env = gymnasium.make(env_id, **kwargs)
    rng = np.random.default_rng(seed)
    out = []
    obs, _ = env.reset(seed=seed)
    for e in range(episodes):
        if e % 2:
            # Odd episodes start next to lava or the goal, so terminations are in the file too.
            cells = env.unwrapped.cells
            targets = np.argwhere(cells >= 2)
            ty, tx = targets[rng.integers(len(targets))]
            for dx, dy, d in ((-1, 0, 0), (1, 0, 2), (0, -1, 1), (0, 1, 3)):
                if 0 <= tx + dx < 21 and 0 <= ty + dy < 21 and cells[ty + dy, tx + dx] == 0:
                    obs, _ = env.reset(options={"pose": (int(tx + dx), int(ty + dy), d)})
                    break
        observations, actions, rewards, terms, truncs = [obs], [], [], [], []
        while True:
            a = int(rng.choice(3, p=[0.2, 0.2, 0.6]))
            obs, r, te, tr, _ = env.step(a)
            observations.append(obs), actions.append(a), rewards.append(r), terms.append(te), truncs.append(tr)
            if te or tr:
                break
        out.append(EpisodeBuffer(id=e, observations=np.array(observations), actions=np.array(actions),
                                 rewards=np.array(rewards), terminations=np.array(terms), truncations=np.array(truncs)))
        obs, _ = env.reset()
    return env, out


def read_csv(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return rows


@pytest.mark.parametrize("n_step", [1, 2])
def test_minari_written_dataset_imports_to_the_same_rows(datasets, tmp_path, n_step):
    env, buffers = gym_episodes("maorl/GridWorld-v0", 4, 8, max_steps=40)
    minari.create_dataset_from_buffers("maorl/gridworld-v0/random-v0", buffers, env=env, algorithm_name="random",
                                       author="maorl", author_email="-", code_permalink="-", description="test")
    folder = datasets / "maorl" / "gridworld-v0" / "random-v0"
    out = tmp_path / "rows.csv"
    cli("dataset", "import", folder, "--n-step", n_step, "--gamma", 0.5, "--out", out)
    rows = read_csv(out)
    # The engine's rule (docs/dataset_format.md, "Datasets from episodes"): from every step an
    # n-step window, cut at a termination, dropped when it runs into a truncation first.
    expected = []
    for b in buffers:
        steps = len(b.actions)
        for t in range(steps):
            reward, k, done = 0.0, 0, False
            while k < n_step and t + k < steps:
                reward += 0.5 ** k * b.rewards[t + k]
                done = bool(b.terminations[t + k])
                k += 1
                if done:
                    break
            if not done and k < n_step:
                continue
            expected.append((b.observations[t], b.actions[t], reward, b.observations[t + k], done))
    assert len(rows) == len(expected)
    assert any(e[4] for e in expected) and sum(bool(b.truncations[-1]) for b in buffers) > 0
    for row, (s, a, r, ns, done) in zip(rows, expected):
        assert [float(row["s0"]), float(row["s1"]), float(row["s2"])] == s.tolist()
        assert int(row["a"]) == a
        assert float(row["r"]) == pytest.approx(float(r), rel=1e-6, abs=1e-7)
        assert [float(row["ns0"]), float(row["ns1"]), float(row["ns2"])] == ns.tolist()
        assert int(row["done"]) == int(done)
    if n_step == 2:  # `maorl dataset info` counts the rows of the default n_step, 2
        assert "transitions=%d\n" % len(expected) in cli("dataset", "info", folder).stdout
