"""maorl.gym against Gymnasium 1.0 itself: its env checker, make, make_vec and
spaces, and step for step against the native maorl.GridWorld.

The native env is the engine's (tests/python/test_env.py checks it against
`maorl env transitions`), so equality with it here means Gymnasium's wrapper
stack (PassiveEnvChecker, OrderEnforcing, SyncVectorEnv) hands the engine's
numbers through unchanged: observations, rewards, both end flags and info.
"""
import os
import pathlib
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

import maorl
import maorl.gym

MAP_FILE = pathlib.Path(os.environ["MAORL_SOURCE_DIR"]) / "docs" / "figures" / "room.txt"
LAYOUTS = [("maorl/GridWorld-v0", {}, "v0"), ("maorl/GridWorld-v1", {}, "v1"),
           ("maorl/GridWorld-v0", {"layout": str(MAP_FILE)}, str(MAP_FILE))]


def floor_poses(cells):
    return [(x, y) for y in range(21) for x in range(21) if cells[y, x] == 0]


@pytest.mark.parametrize("env_id,kwargs,_", LAYOUTS)
@pytest.mark.parametrize("render_mode", [None, "rgb_array", "ansi"])
def test_env_checker_passes_without_a_warning(env_id, kwargs, _, render_mode):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gymnasium.make(env_id, render_mode=render_mode, **kwargs)
    # Gymnasium reads -v0 and -v1 as versions of one environment and says so on
    # making -v0 (docs/python.md): that is the only warning make may give.
    expected = ["The environment maorl/GridWorld-v0 is out of date"] if env_id.endswith("-v0") else []
    assert [str(w.message).split(". ")[0].replace("\x1b[33mWARN: ", "") for w in caught] == expected
    with warnings.catch_warnings():
        # Gymnasium reports most API deviations as warnings, not errors.
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    assert isinstance(env.unwrapped, gymnasium.Env)
    assert env.spec.id == env_id


def test_spaces_and_info_follow_gymnasium():
    env = gymnasium.make("maorl/GridWorld-v0")
    assert env.action_space == spaces.Discrete(3)
    assert env.observation_space == spaces.Box(np.array([-10, -10, -1], np.float32), np.array([10, 10, 2], np.float32),
                                               (3,), np.float32)
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == (3,) and obs in env.observation_space
    assert set(info) == {"pose", "reason", "episode"} and info["reason"] == "none"
    x, y, d = info["pose"]
    assert obs.tolist() == [x - 10, y - 10, d - 1]
    obs, reward, terminated, truncated, info = env.step(2)
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
    assert set(info) == {"pose", "reason"}
    assert env.unwrapped.metadata["render_modes"] == ["rgb_array", "ansi"]


def run_side_by_side(gym_env, native, rng, episodes, seed, counts):
    """Same seed, same actions: every tuple must be equal. Counts how the episodes ended."""
    g_obs, g_info = gym_env.reset(seed=seed)
    n_obs, n_info = native.reset(seed=seed)
    for episode in range(episodes):
        if episode > 0:
            # Half the episodes start from a random floor pose, so goal and lava ends happen too.
            options = None
            if episode % 2:
                x, y = floor_poses(native.cells)[rng.integers(len(floor_poses(native.cells)))]
                options = {"pose": (x, y, int(rng.integers(4)))}
            g_obs, g_info = gym_env.reset(options=options)
            n_obs, n_info = native.reset(options=options)
        assert g_obs.dtype == n_obs.dtype == np.float32
        assert np.array_equal(g_obs, n_obs) and g_info == n_info
        while True:
            action = int(rng.choice(3, p=[0.2, 0.2, 0.6]))
            g = gym_env.step(np.int64(action))
            n = native.step(action)
            assert np.array_equal(g[0], n[0]) and g[0].dtype == np.float32
            assert g[1] == n[1] and type(g[1]) is float
            assert (g[2], g[3]) == (n[2], n[3])
            assert g[4] == n[4]
            if n[2] or n[3]:
                counts[n[4]["reason"]] = counts.get(n[4]["reason"], 0) + 1
                break


@pytest.mark.parametrize("env_id,kwargs,layout", LAYOUTS)
def test_steps_equal_the_native_env(env_id, kwargs, layout):
    counts = {}
    for seed in range(4):
        gym_env = gymnasium.make(env_id, max_steps=60, **kwargs)
        native = maorl.GridWorld(layout, max_steps=60)
        run_side_by_side(gym_env, native, np.random.default_rng(seed), 30, seed, counts)
    # The comparison covered every way an episode ends (room.txt's lava sits in a corner of a small room).
    assert counts.get("truncated", 0) > 0 and counts.get("goal", 0) > 0 and counts.get("lava", 0) > 0, counts


def test_reward_settings_reach_the_native_env():
    kwargs = dict(reward_mode="large", wall_penalty=-0.5, max_steps=40)
    counts = {}
    run_side_by_side(gymnasium.make("maorl/GridWorld-v0", **kwargs), maorl.GridWorld("v0", **kwargs),
                     np.random.default_rng(7), 20, 11, counts)
    assert counts.get("truncated", 0) > 0


def test_seeding():
    env = gymnasium.make("maorl/GridWorld-v1")
    native = maorl.GridWorld("v1")
    directions = set()
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        n_obs, _ = native.reset(seed=seed)
        assert np.array_equal(obs, n_obs)
        directions.add(info["pose"][2])
        assert env.unwrapped.np_random_seed == seed
        # reset() without a seed continues the engine's generator as the native env does.
        for _ in range(3):
            assert np.array_equal(env.reset()[0], native.reset()[0])
    assert len(directions) > 1  # the start direction depends on the seed
    # Two environments with one seed agree; the seed of `maorl run --seed s` is the seed here.
    a, b = gymnasium.make("maorl/GridWorld-v1"), gymnasium.make("maorl/GridWorld-v1")
    assert [a.reset(seed=5)[0].tolist()] + [a.reset()[0].tolist() for _ in range(5)] == \
           [b.reset(seed=5)[0].tolist()] + [b.reset()[0].tolist() for _ in range(5)]


def test_rgb_array_draws_the_map_and_the_agent():
    k = 8
    env = gymnasium.make("maorl/GridWorld-v0", layout=str(MAP_FILE), render_mode="rgb_array", cell_pixels=k)
    cells = maorl.GridWorld(str(MAP_FILE)).cells
    assert len({tuple(c) for c in maorl.gym.CELL_COLOURS}) == 4
    # An asymmetric pose (x != y) on an asymmetric map: a transposed image puts the agent elsewhere.
    for direction in range(4):
        env.reset(options={"pose": (5, 2, direction)})
        image = env.render()
        assert image.dtype == np.uint8 and image.shape == (21 * k, 21 * k, 3)
        red = np.all(image == maorl.gym.AGENT_COLOUR, axis=2)
        rows, cols = np.nonzero(red)
        assert rows.size > 0
        assert rows.min() >= 2 * k and rows.max() < 3 * k and cols.min() >= 5 * k and cols.max() < 6 * k
        # The triangle's wide base is behind the agent and its narrow tip ahead (0 east, 1 south, 2 west, 3 north):
        # fewer red pixels on the foremost line across the facing direction than on the hindmost.
        ahead = {0: cols, 1: rows, 2: -cols, 3: -rows}[direction]
        assert np.sum(ahead == ahead.max()) < np.sum(ahead == ahead.min()), direction
        # Across the facing direction the triangle is symmetric about the cell's centre line.
        across = {0: rows, 1: cols, 2: rows, 3: cols}[direction] % k
        assert across.mean() == pytest.approx((k - 1) / 2), direction
        # Every other pixel is its cell's colour: floor, wall, lava, goal.
        expected = np.repeat(np.repeat(maorl.gym.CELL_COLOURS[cells], k, axis=0), k, axis=1)
        assert np.array_equal(image[~red], expected[~red])
    goal = np.argwhere(cells == 3)[0]
    lava = np.argwhere(cells == 2)[0]
    assert image[goal[0] * k, goal[1] * k].tolist() == [0, 255, 0]
    assert image[lava[0] * k, lava[1] * k].tolist() == [255, 128, 0]
    assert image[0, 0].tolist() == [100, 100, 100]
    ansi = gymnasium.make("maorl/GridWorld-v0", render_mode="ansi")
    ansi.reset(seed=0)
    assert ansi.render() == ansi.unwrapped.native.render()


def test_make_vec_sync_equals_native_envs():
    n, seed = 3, 40
    vec = gymnasium.make_vec("maorl/GridWorld-v0", num_envs=n, vectorization_mode="sync", max_steps=25)
    assert vec.single_action_space == spaces.Discrete(3)
    natives = [maorl.GridWorld("v0", max_steps=25) for _ in range(n)]
    obs, info = vec.reset(seed=seed)
    assert obs.shape == (n, 3) and obs.dtype == np.float32
    assert np.array_equal(obs, np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(natives)]))
    rng = np.random.default_rng(0)
    ended = np.zeros(n, bool)
    truncations = 0
    for _ in range(80):
        actions = rng.integers(0, 3, n)
        obs, rewards, terminated, truncated, info = vec.step(actions)
        for i, e in enumerate(natives):
            # Gymnasium 1.0's next-step autoreset: the step after an episode ends is a reset() with reward 0.
            if ended[i]:
                expected = (e.reset()[0], 0.0, False, False)
            else:
                expected = e.step(int(actions[i]))[:4]
            assert np.array_equal(obs[i], expected[0])
            assert (rewards[i], terminated[i], truncated[i]) == tuple(expected[1:]), i
        ended = terminated | truncated
        truncations += int(truncated.sum())
    assert truncations >= n
    vec.close()


def test_maorl_alone_does_not_import_gymnasium():
    code = "import sys, maorl; assert 'gymnasium' not in sys.modules; maorl.GridWorld('v0').reset(seed=0)"
    subprocess.run([sys.executable, "-c", code], check=True)
    # The module:id form of gymnasium.make imports maorl.gym itself.
    code = "import gymnasium; e = gymnasium.make('maorl.gym:maorl/GridWorld-v1'); print(e.unwrapped.layout)"
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    assert out.strip() == "v1"


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError):
        gymnasium.make("maorl/GridWorld-v0", render_mode="rgb")
    with pytest.raises(ValueError):
        gymnasium.make("maorl/GridWorld-v0", cell_pixels=0)
    with pytest.raises(maorl.LayoutError):
        gymnasium.make("maorl/GridWorld-v0", layout="no-such-map.txt")
