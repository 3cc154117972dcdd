"""The engine's one-step dynamics against MiniGrid 3.2.0's own `step`.

For every floor pose (x, y, dir) and every action (0 left, 1 right, 2 forward,
MiniGrid's Actions.left/right/forward) the next position, next direction and
termination of `maorl env transitions` must equal what MiniGridEnv.step does
from that pose, row for row, and so must the native maorl.GridWorld's step.
Two families of maps are checked:

1. the engine's maps (v0, v1 and the map file docs/figures/room.txt), built
   as a MiniGridEnv subclass whose _gen_grid places Wall, Lava and Goal at
   the cells of `maorl env show`;
2. maps MiniGrid generates itself (LavaCrossing, LavaGap, DistShift at seed 0),
   stepped in MiniGrid's own environment classes and loaded into the engine as
   21 x 21 map files (the generated grid in the top-left corner, wall around it).

Rewards differ by design (docs/environment.md, "MiniGrid parity"): only their
sign pattern must agree, positive exactly on the rows that reach the goal.
Episode ends differ in one place, a terminal on the last allowed step, which
the last test pins down.
"""
import csv
import io
import os
import pathlib
import subprocess

import gymnasium
import minigrid  # noqa: F401  (importing it registers the MiniGrid-* ids with Gymnasium)
import numpy as np
import pytest
from minigrid.core.grid import Grid
from minigrid.core.mission import MissionSpace
from minigrid.core.world_object import Goal, Lava, Wall
from minigrid.minigrid_env import MiniGridEnv

import maorl

MAORL = os.environ["MAORL_BIN"]
ROOM = pathlib.Path(os.environ["MAORL_SOURCE_DIR"]) / "docs" / "figures" / "room.txt"
SIZE = 21
MAX_STEPS = 4 * SIZE * SIZE
OBJECTS = {"#": Wall, "L": Lava, "G": Goal}
# MiniGrid's pprint_grid draws each cell as two characters; these are its
# agent glyphs and object codes in the engine's one-character map alphabet.
MINIGRID_GLYPHS = {">": ">", "V": "v", "<": "<", "^": "^", "WG": "#", "VR": "L", "GG": "G", "  ": "."}
# MiniGrid's lava-family maps, each at generator seed 0 (the first seed, so the
# instances are fixed by the pinned minigrid version and nothing was chosen).
GENERATED = ["MiniGrid-LavaCrossingS9N1-v0", "MiniGrid-LavaCrossingS9N3-v0", "MiniGrid-LavaCrossingS11N5-v0",
             "MiniGrid-LavaGapS7-v0", "MiniGrid-DistShift1-v0", "MiniGrid-DistShift2-v0"]


def cli(*args):
    result = subprocess.run([MAORL, *map(str, args)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return result.stdout


def our_map(layout):
    lines = cli("env", "show", "--env", layout).splitlines()
    assert len(lines) == SIZE and all(len(line) == SIZE for line in lines), lines
    return lines


def our_table(layout):
    """`maorl env transitions` as {(x, y, dir, action): (nx, ny, ndir, done, reward)}."""
    table = {}
    for row in csv.DictReader(io.StringIO(cli("env", "transitions", "--env", layout))):
        key = tuple(int(row[k]) for k in ("x", "y", "dir", "action"))
        assert key not in table, f"row {key} twice"
        table[key] = (int(row["nx"]), int(row["ny"]), int(row["ndir"]), int(row["done"]), float(row["reward"]))
    return table


class MapEnv(MiniGridEnv):
    """A MiniGrid environment whose grid is one of the engine's text maps."""

    def __init__(self, lines, max_steps=MAX_STEPS):
        self.lines = lines
        # see_through_walls only skips the visibility pass of the egocentric
        # observation, which the dynamics never read.
        super().__init__(mission_space=MissionSpace(mission_func=lambda: "get to the green goal square"),
                         width=len(lines[0]), height=len(lines), max_steps=max_steps, see_through_walls=True)

    def _gen_grid(self, width, height):
        self.grid = Grid(width, height)
        for y, line in enumerate(self.lines):
            for x, char in enumerate(line):
                if char in OBJECTS:
                    self.grid.set(x, y, OBJECTS[char]())
                elif char == "S":
                    self.agent_pos, self.agent_dir = (x, y), 0
                else:
                    assert char == ".", char


def map_from_minigrid(env):
    """A MiniGrid grid as an engine map: its cells in the top-left corner, wall elsewhere."""
    lines = [["#"] * SIZE for _ in range(SIZE)]
    for y in range(env.height):
        for x in range(env.width):
            cell = env.grid.get(x, y)
            lines[y][x] = "." if cell is None else {"wall": "#", "lava": "L", "goal": "G"}[cell.type]
    x, y = env.agent_pos
    assert lines[y][x] == "."
    lines[y][x] = "S"
    return ["".join(line) for line in lines]


def minigrid_table(env):
    """MiniGrid's own step from every pose it can stand on (an empty cell), as our_table's dict.

    The step count is reset before each step, so a goal always pays MiniGrid's
    reward for a first step, 1 - 0.9 / max_steps.
    """
    table = {}
    for y in range(env.height):
        for x in range(env.width):
            if env.grid.get(x, y) is not None:
                continue
            for direction in range(4):
                for action in (env.actions.left, env.actions.right, env.actions.forward):
                    env.agent_pos, env.agent_dir, env.step_count = (x, y), direction, 0
                    _, reward, terminated, truncated, _ = env.step(action)
                    assert not truncated
                    nx, ny = env.agent_pos
                    table[(x, y, direction, int(action))] = (int(nx), int(ny), int(env.agent_dir), int(terminated),
                                                            float(reward))
    return table


def mismatches(ours, theirs):
    """Rows whose next position, direction or termination differ, or that only one side has."""
    out = []
    for key in sorted(set(ours) | set(theirs), key=lambda k: (k[1], k[0], k[2], k[3])):
        if key not in theirs:
            out.append(f"(x, y, dir, action) = {key}: ours only, MiniGrid cannot stand there")
        elif key not in ours:
            out.append(f"(x, y, dir, action) = {key}: MiniGrid only, missing from our table")
        elif ours[key][:4] != theirs[key][:4]:
            out.append(f"(x, y, dir, action) = {key}: ours (nx, ny, ndir, done) = {ours[key][:4]}, "
                       f"MiniGrid {theirs[key][:4]}")
    return out


def assert_transitions_equal(ours, theirs):
    bad = mismatches(ours, theirs)
    if bad:
        pytest.fail(f"{len(bad)} of {len(set(ours) | set(theirs))} rows differ; the first:\n" + "\n".join(bad[:10]))


def assert_reward_signs_agree(ours, theirs, lines, max_steps):
    """Positive exactly on the rows that arrive on the goal, on both sides; lava pays only ours."""
    goal_rows = {k for k, v in theirs.items() if v[3] and lines[v[1]][v[0]] == "G"}
    lava_rows = {k for k, v in theirs.items() if v[3] and lines[v[1]][v[0]] == "L"}
    # The check means nothing on a map where no row reaches the goal or lava.
    assert goal_rows and lava_rows
    assert {k for k, v in theirs.items() if v[4] > 0} == goal_rows
    assert {k for k, v in ours.items() if v[4] > 0} == goal_rows
    assert all(theirs[k][4] == pytest.approx(1 - 0.9 / max_steps) for k in goal_rows)
    assert all(ours[k][4] < 0 for k in lava_rows) and all(theirs[k][4] == 0 for k in lava_rows)


def assert_native_env_agrees(layout, theirs):
    """maorl.GridWorld started at each pose steps where MiniGrid does; its observation is (x - 10, y - 10, dir - 1)."""
    env = maorl.GridWorld(layout)
    for (x, y, direction, action), (nx, ny, ndir, done, _) in theirs.items():
        env.reset(options={"pose": (x, y, direction)})
        obs, _, terminated, truncated, info = env.step(action)
        assert (info["pose"], terminated, truncated) == ((nx, ny, ndir), bool(done), False), (x, y, direction, action)
        assert obs.tolist() == [nx - 10, ny - 10, ndir - 1]


def assert_pictures_agree(layout, env, lines):
    """Our render and MiniGrid's pprint_grid draw the same picture for a spread of poses.

    This pins the conventions the tables rely on: x is MiniGrid's column and y
    its row, and direction d points the same way on both sides.
    """
    ours = maorl.GridWorld(layout)
    floor = [(x, y) for y in range(env.height) for x in range(env.width) if env.grid.get(x, y) is None]
    for x, y in floor[::max(1, len(floor) // 12)]:
        for direction in range(4):
            env.agent_pos, env.agent_dir = (x, y), direction
            picture = ["".join(MINIGRID_GLYPHS[row[i:i + 2]] if row[i:i + 2] in MINIGRID_GLYPHS
                               else MINIGRID_GLYPHS[row[i]] for i in range(0, len(row), 2))
                       for row in env.pprint_grid().splitlines()]
            ours.reset(options={"pose": (x, y, direction)})
            drawn = [row[:env.width].replace("S", ".") for row in ours.render().splitlines()[:env.height]]
            assert drawn == picture, f"pose {(x, y, direction)}"


@pytest.mark.parametrize("layout", ["v0", "v1", str(ROOM)], ids=["v0", "v1", "room"])
def test_our_maps_step_as_in_minigrid(layout):
    lines = our_map(layout)
    native = maorl.GridWorld(layout)
    # The map text and the native env's cell codes (0 floor, 1 wall, 2 lava, 3 goal) are one map.
    codes = np.array([[".#LGS".index(c) % 4 for c in line] for line in lines])
    assert (native.cells == codes).all()
    env = MapEnv(lines)
    env.reset(seed=0)
    assert (env.width, env.height, tuple(env.agent_pos)) == (SIZE, SIZE, tuple(native.start))

    ours, theirs = our_table(layout), minigrid_table(env)
    expected_rows = {"v0": 3996, "v1": 3876}.get(layout, 12 * sum(line.count(".") + line.count("S") for line in lines))
    assert len(ours) == expected_rows
    assert_transitions_equal(ours, theirs)
    assert_reward_signs_agree(ours, theirs, lines, MAX_STEPS)
    assert_native_env_agrees(layout, theirs)
    assert_pictures_agree(layout, env, lines)


@pytest.mark.parametrize("env_id", GENERATED)
def test_minigrid_lava_maps_step_as_in_the_engine(env_id, tmp_path):
    env = gymnasium.make(env_id).unwrapped
    env.reset(seed=0)
    lines = map_from_minigrid(env)
    map_file = tmp_path / f"{env_id}.txt"
    map_file.write_text("\n".join(lines) + "\n")
    assert our_map(map_file) == lines

    ours, theirs = our_table(map_file), minigrid_table(env)
    assert_transitions_equal(ours, theirs)
    assert_reward_signs_agree(ours, theirs, lines, env.max_steps)
    assert_native_env_agrees(str(map_file), theirs)
    assert_pictures_agree(str(map_file), env, lines)


def test_a_terminal_on_the_last_step_is_only_terminal_in_the_engine():
    """MiniGrid flags truncation whenever step_count reaches max_steps, even on the
    terminating step; the engine's terminal on the last allowed step is not truncated.
    A rotation on the last step truncates on both sides."""
    lines = our_map("v0")
    gx, gy = maorl.GridWorld("v0").goal
    assert lines[gy][gx - 1] == "."
    for max_steps in (1, 3):
        for last_action, minigrid_ends, engine_ends in ((2, (True, True), (True, False)),
                                                        (0, (False, True), (False, True))):
            theirs, ours = MapEnv(lines, max_steps=max_steps), maorl.GridWorld("v0", max_steps=max_steps)
            theirs.reset(seed=0)
            theirs.agent_pos, theirs.agent_dir = (gx - 1, gy), 0
            ours.reset(options={"pose": (gx - 1, gy, 0)})
            # Left-right pairs use up all steps but the last and leave both facing the goal.
            for action in (0, 1) * ((max_steps - 1) // 2):
                assert theirs.step(action)[2:4] == (False, False) and ours.step(action)[2:4] == (False, False)
            assert theirs.step(last_action)[2:4] == minigrid_ends
            assert ours.step(last_action)[2:4] == engine_ends
