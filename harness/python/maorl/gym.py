"""The engine's GridWorld as a Gymnasium 1.x environment (docs/python.md, "Gymnasium").

Importing this module registers

- ``maorl/GridWorld-v0``: the report's GridWorld-v0 layout,
- ``maorl/GridWorld-v1``: its GridWorld-v1 layout,

and either id takes any map by keyword: ``gymnasium.make("maorl/GridWorld-v0",
layout="path/to/map.txt")`` (the id then only names the default layout). The
other keywords are maorl.GridWorld's (reward_mode, step_penalty, wall_penalty,
max_steps) plus ``render_mode`` ("rgb_array" or "ansi") and ``cell_pixels``.
``gymnasium.make("maorl.gym:maorl/GridWorld-v0")`` imports this module itself.

Every step is the native maorl.GridWorld's (the C++ engine), so the
observations, rewards, terminated and truncated flags and infos equal the
native environment's for the same seed and actions. Gymnasium is needed here
only: ``import maorl`` does not import it.
"""
from typing import Any, Optional, SupportsFloat, Tuple

import gymnasium
import numpy as np
from gymnasium import spaces

from . import _core

ENV_IDS = ("maorl/GridWorld-v0", "maorl/GridWorld-v1")

# Cell codes of maorl.GridWorld.cells (env/layout.h): 0 floor, 1 wall, 2 lava,
# 3 goal. Colours are MiniGrid's, so an image reads like MiniGrid's render.
CELL_COLOURS = np.array([[0, 0, 0],        # floor: black
                         [100, 100, 100],  # wall: grey
                         [255, 128, 0],    # lava: orange
                         [0, 255, 0]],     # goal: green
                        dtype=np.uint8)
AGENT_COLOUR = np.array([255, 0, 0], dtype=np.uint8)  # the agent: a red triangle pointing where it faces


def agent_mask(cell_pixels: int, direction: int) -> np.ndarray:
    """(k, k) bool mask of the agent's triangle in one cell, pointing east, south, west or north (0..3).

    The triangle is MiniGrid's: its base at 12% of the cell, its tip at 87%,
    from 19% to 81% across, tested at pixel centres.
    """
    centres = (np.arange(cell_pixels) + 0.5) / cell_pixels
    v, u = np.meshgrid(centres, centres, indexing="ij")  # v down (rows), u right (columns)
    east = (u >= 0.12) & (u <= 0.87) & (np.abs(v - 0.5) <= 0.31 * (0.87 - u) / 0.75)
    # np.rot90 turns counter-clockwise for positive k; south is a quarter turn clockwise in the image (y grows down).
    return np.rot90(east, k=-int(direction))


class GridWorldEnv(gymnasium.Env):
    """GridWorld-v0 / v1 of the MAORL report as a gymnasium.Env over the native maorl.GridWorld.

    Spaces: ``Discrete(3)`` actions (0 rotate left, 1 rotate right, 2 forward)
    and ``Box([-10, -10, -1], [10, 10, 2], (3,), float32)`` observations
    ``[x - 10, y - 10, dir - 1]``. ``reset(seed=s)`` seeds the engine's
    start-direction generator as ``maorl run --seed s`` seeds its training
    environment (and Gymnasium's ``np_random``, which the dynamics do not use);
    ``reset()`` continues it. ``options={"pose": (x, y, dir)}`` starts from a
    floor pose. ``info`` is the native one: ``{"pose": (x, y, dir), "reason":
    "none"|"goal"|"lava"|"truncated"}``, plus ``"episode"`` after reset.
    Episodes truncate after ``max_steps`` steps (the engine's own limit, 1764
    by default), so the registered ids add no TimeLimit wrapper.

    ``render_mode="rgb_array"``: ``render()`` returns a ``(21 k, 21 k, 3)``
    uint8 image, row y and column x of the grid at pixels ``[y k:(y + 1) k,
    x k:(x + 1) k]`` with k = ``cell_pixels``: floor black, wall grey, lava
    orange, goal green, the agent a red triangle pointing where it faces.
    ``render_mode="ansi"``: the native text map.
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 8}

    def __init__(self, layout: Any = "v0", *, render_mode: Optional[str] = None, cell_pixels: int = 8,
                 reward_mode: str = "small", step_penalty: Optional[float] = None, wall_penalty: float = 0.0,
                 max_steps: int = 1764) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError("render_mode must be None, 'rgb_array' or 'ansi', got %r" % (render_mode,))
        if isinstance(cell_pixels, bool) or not isinstance(cell_pixels, (int, np.integer)) or not 1 <= cell_pixels <= 64:
            raise ValueError("cell_pixels must be an integer in [1, 64], got %r" % (cell_pixels,))
        self.native = _core.GridWorld(layout, reward_mode=reward_mode, step_penalty=step_penalty,
                                      wall_penalty=wall_penalty, max_steps=max_steps)
        self.render_mode = render_mode
        self.cell_pixels = int(cell_pixels)
        self.action_space = spaces.Discrete(3)
        self.observation_space = spaces.Box(low=np.array([-10.0, -10.0, -1.0], dtype=np.float32),
                                            high=np.array([10.0, 10.0, 2.0], dtype=np.float32),
                                            shape=(3,), dtype=np.float32)
        self._started = False
        # The map's colours, drawn once: render() copies them and adds the agent.
        k = self.cell_pixels
        self._background = np.repeat(np.repeat(CELL_COLOURS[self.native.cells], k, axis=0), k, axis=1)

    def reset(self, *, seed: Optional[int] = None,
              options: Optional[dict] = None) -> Tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        obs, info = self.native.reset(seed=seed, options=options)
        self._started = True
        return obs, info

    def step(self, action: Any) -> Tuple[np.ndarray, SupportsFloat, bool, bool, dict]:
        return self.native.step(action)

    def render(self) -> Any:
        if self.render_mode == "ansi":
            return self.native.render()
        if self.render_mode != "rgb_array":
            return None
        image = self._background.copy()
        if self._started:
            x, y, direction = self.native.pose
            k = self.cell_pixels
            cell = image[y * k:(y + 1) * k, x * k:(x + 1) * k]
            cell[agent_mask(k, direction)] = AGENT_COLOUR
        return image

    def close(self) -> None:
        self.native.close()

    @property
    def pose(self) -> Tuple[int, int, int]:
        """The agent's (x, y, dir)."""
        return self.native.pose

    @property
    def layout(self) -> str:
        """The layout's name ('v0', 'v1' or the map file's stem)."""
        return self.native.layout

    @property
    def cells(self) -> np.ndarray:
        """(21, 21) uint8 indexed [y, x]: 0 floor, 1 wall, 2 lava, 3 goal."""
        return self.native.cells

    @property
    def max_steps(self) -> int:
        return self.native.max_steps


def _register() -> None:
    for env_id, layout in zip(ENV_IDS, ("v0", "v1")):
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="maorl.gym:GridWorldEnv", kwargs={"layout": layout})


_register()
