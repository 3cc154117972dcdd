# maorl.GridWorld against the engine's one-step transition table
# (`maorl env transitions`), and the Gymnasium conventions.
import csv
import io

import numpy as np
import pytest

import maorl
from conftest import MAP_FILE, cli

LAYOUTS = ["v0", "v1", str(MAP_FILE)]


def transition_table(layout):
    text = cli("env", "transitions", "--env", layout).stdout
    table = {}
    for row in csv.DictReader(io.StringIO(text)):
        key = (int(row["x"]), int(row["y"]), int(row["dir"]), int(row["action"]))
        table[key] = (int(row["nx"]), int(row["ny"]), int(row["ndir"]), np.float32(row["reward"]), row["done"] == "1")
    return table


@pytest.mark.parametrize("layout", LAYOUTS)
def test_random_episodes_equal_the_cpp_transition_table(layout):
    table = transition_table(layout)
    env = maorl.GridWorld(layout)
    steps_checked = 0
    for seed in range(10):
        rng = np.random.default_rng(seed)
        obs, info = env.reset(seed=seed)
        x, y, d = info["pose"]
        assert obs.dtype == np.float32 and obs.shape == (3,)
        assert obs.tolist() == [x - 10, y - 10, d - 1]
        assert (x, y) == env.start
        for t in range(400):
            a = int(rng.integers(3))
            nx, ny, nd, reward, done = table[(x, y, d, a)]
            obs, r, terminated, truncated, info = env.step(a)
            assert info["pose"] == (nx, ny, nd), (layout, seed, t)
            assert obs.tolist() == [nx - 10, ny - 10, nd - 1]
            assert np.float32(r) == reward
            assert terminated == done
            assert not truncated
            assert info["reason"] in ("none", "goal", "lava")
            assert (info["reason"] != "none") == done
            steps_checked += 1
            x, y, d = nx, ny, nd
            if terminated:
                break
    assert steps_checked > 100


def test_reset_with_a_seed_is_deterministic():
    a, b = maorl.GridWorld("v0"), maorl.GridWorld("v0")
    starts = []
    for seed in range(10):
        oa, ia = a.reset(seed=seed)
        ob, ib = b.reset(seed=seed)
        assert np.array_equal(oa, ob) and ia == ib
        starts.append(ia["pose"][2])
        # the generator continues without a seed, identically
        assert a.reset()[1]["pose"] == b.reset()[1]["pose"]
    assert len(set(starts)) > 1  # the start direction depends on the seed


def test_reset_seed_matches_the_engine_training_env(tmp_path):
    # reset(seed=s) seeds as `maorl run --seed s` seeds its training env
    # ("env.train"): the pose after the run's first step (snapshot at step 1)
    # must be reachable in one action from the start direction Python draws.
    table = transition_table("v1")
    for seed in (0, 3, 7):
        out = tmp_path / ("run%d" % seed)
        cli("run", "--env", "v1", "--agent", "online", "--episodes", "1", "--seed", seed, "--snapshot-every", 1,
            "--set", "env.max_steps=2", "--out", out)
        snap = maorl.read_snapshot(out / "snapshots" / ("step_%012d.snap" % 1))
        after = (int(snap["TrainEnv.x"][0]), int(snap["TrainEnv.y"][0]), int(snap["TrainEnv.dir"][0]))
        env = maorl.GridWorld("v1")
        _, info = env.reset(seed=seed)
        x, y, d = info["pose"]
        assert after in {table[(x, y, d, a)][:3] for a in range(3)}
        assert int(snap["TrainEnv.episode_index"][0]) == 0


def test_reset_from_a_pose_and_truncation():
    env = maorl.GridWorld("v0", max_steps=5)
    obs, info = env.reset(seed=1, options={"pose": (3, 4, 2)})
    assert info["pose"] == (3, 4, 2) and obs.tolist() == [-7, -6, 1]
    for t in range(5):
        obs, r, terminated, truncated, info = env.step(0)
    assert truncated and not terminated and info["reason"] == "truncated"
    with pytest.raises(ValueError, match="call reset"):
        env.step(0)


def test_spaces_and_render():
    env = maorl.GridWorld("v0")
    assert env.action_space.n == 3
    assert env.observation_space.shape == (3,)
    assert env.observation_space.low.tolist() == [-10, -10, -1]
    assert env.observation_space.high.tolist() == [10, 10, 2]
    assert env.observation_space.dtype == np.float32
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.action_space.contains(2) and not env.action_space.contains(3)
    text = env.render()
    lines = text.splitlines()
    assert len(lines) == 21 and all(len(l) == 21 for l in lines)
    x, y, d = env.pose
    assert lines[y][x] == ">v<^"[d]
    assert "G" in text and "#" in text
    doc = maorl.GridWorld.__doc__
    for section in ("Action Space", "Observation Space", "Rewards", "Starting State", "Episode End", "Arguments"):
        assert section in doc
