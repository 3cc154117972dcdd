"""Type stubs of the compiled engine module maorl._core (harness/python/module.cpp; docs/python.md).

The package maorl re-exports every name here (harness/python/maorl/__init__.py)."""

import os
from typing import Any, Mapping, Optional, Sequence, Tuple, TypedDict, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, os.PathLike[str]]
_Rows = Union[npt.NDArray[np.floating[Any]], Mapping[str, npt.ArrayLike]]

__version__: str
isa: str  # the instruction-set level the engine was built for (state hashes depend on it)

class LayoutError(FileNotFoundError, ValueError):
    """An unknown layout: neither 'v0', 'v1' nor an existing map file."""

class Discrete:
    n: int
    start: int
    shape: Tuple[()]
    dtype: np.dtype[Any]
    def __init__(self, n: int, start: int = 0) -> None: ...
    def sample(self, rng: Optional[np.random.Generator] = None) -> int: ...
    def contains(self, x: Any) -> bool: ...
    def __contains__(self, x: Any) -> bool: ...

class Box:
    low: npt.NDArray[Any]
    high: npt.NDArray[Any]
    shape: Tuple[int, ...]
    dtype: np.dtype[Any]
    def __init__(self, low: npt.ArrayLike, high: npt.ArrayLike, shape: Optional[Sequence[int]] = None,
                 dtype: npt.DTypeLike = np.float32) -> None: ...
    def sample(self, rng: Optional[np.random.Generator] = None) -> npt.NDArray[Any]: ...
    def contains(self, x: Any) -> bool: ...
    def __contains__(self, x: Any) -> bool: ...

class StepInfo(TypedDict):
    pose: Tuple[int, int, int]
    reason: str  # 'none' | 'goal' | 'lava' | 'truncated'

class ResetInfo(TypedDict):
    pose: Tuple[int, int, int]
    reason: str
    episode: int

class GridWorld:
    """GridWorld-v0 / v1 (MiniGrid semantics) stepped by the C++ engine; Gymnasium API."""
    action_space: Discrete
    observation_space: Box
    metadata: dict[str, Any]
    render_mode: str
    def __init__(self, layout: _Path = "v0", *, reward_mode: str = "small", step_penalty: Optional[float] = None,
                 wall_penalty: float = 0.0, max_steps: int = 1764, render_mode: Optional[str] = None) -> None: ...
    def reset(self, seed: Optional[int] = None,
              options: Optional[Mapping[str, Any]] = None) -> Tuple[npt.NDArray[np.float32], ResetInfo]: ...
    def step(self, action: int) -> Tuple[npt.NDArray[np.float32], float, bool, bool, StepInfo]: ...
    def render(self) -> str: ...
    def close(self) -> None: ...
    @property
    def pose(self) -> Tuple[int, int, int]: ...
    @property
    def layout(self) -> str: ...
    @property
    def start(self) -> Tuple[int, int]: ...
    @property
    def goal(self) -> Tuple[int, int]: ...
    @property
    def cells(self) -> npt.NDArray[np.uint8]: ...
    @property
    def max_steps(self) -> int: ...
    @property
    def unwrapped(self) -> "GridWorld": ...

class Dataset(TypedDict):
    s: npt.NDArray[np.float32]      # (M, 3)
    a: npt.NDArray[np.int32]        # (M,)
    r: npt.NDArray[np.float32]      # (M,)
    ns: npt.NDArray[np.float32]     # (M, 3)
    done: npt.NDArray[np.bool_]     # (M,)
    steps: npt.NDArray[np.int32]    # (M,)

def dataset(layout: _Path = "v0", n_step: int = 2, include_lava_actions: bool = False,
            exclude_lava_neighbours: bool = False, deduplicate: bool = True, gamma: float = 0.98,
            reward_mode: str = "small", step_penalty: Optional[float] = None, wall_penalty: float = 0.0) -> Dataset: ...

def transition_rows(dataset: Mapping[str, npt.ArrayLike]) -> npt.NDArray[np.float32]: ...

class AlignInfo(TypedDict):
    mmd_before: float
    mmd_after: float
    iterations: int
    nonzero_priorities: int
    capacity_sum: float

def align(dataset: _Rows, rollout: _Rows, lengthscale: float = 0.5, truncate: float = 1e-3, iterations: int = 100,
          capacity_sum: Optional[float] = None,
          rollout_weights: Optional[npt.ArrayLike] = None, optimizer: str = "pgd",
          tolerance: float = 0.0) -> Tuple[npt.NDArray[np.float64], AlignInfo]: ...

def run(config: Optional[_Path] = None, *, out: Optional[_Path] = None, progress: bool = False,
        **overrides: Any) -> dict[str, Any]: ...
def resume(snapshot: _Path, *, out: Optional[_Path] = None, progress: bool = False) -> dict[str, Any]: ...
def verify(run_dir: _Path, verbose: bool = False) -> bool: ...
def config_reference() -> str: ...
def read_snapshot(path: _Path) -> dict[str, Any]: ...
def read_metrics(run_dir: _Path) -> Any: ...  # numpy structured array, or pandas.DataFrame if pandas is importable

# The value learners' pieces on arrays (models/offline_baselines.h; docs/python.md "Losses of the value learners").
_Hidden = Union[int, Sequence[int]]
_Floats = npt.ArrayLike

def mlp_layout(hidden: _Hidden = 32, inputs: int = 3, actions: int = 3) -> list[Tuple[str, int, Tuple[int, ...]]]: ...
def mlp_forward(params: _Floats, inputs: _Floats, *, hidden: _Hidden = 32, actions: int = 3) -> npt.NDArray[np.float32]: ...
def dqn_targets(params: _Floats, state: _Floats, action: npt.ArrayLike, reward: _Floats, next_state: _Floats,
                done: npt.ArrayLike, discount: _Floats, *, target_params: Optional[_Floats] = None, hidden: _Hidden = 32,
                actions: int = 3) -> npt.NDArray[np.float32]: ...
def cql_loss(params: _Floats, state: _Floats, action: npt.ArrayLike, reward: _Floats, next_state: _Floats,
             done: npt.ArrayLike, discount: _Floats, *, target_params: Optional[_Floats] = None, alpha: float = 1.0,
             hidden: _Hidden = 32, actions: int = 3,
             row_weight: Optional[_Floats] = None) -> Tuple[float, float, float, npt.NDArray[np.float32]]: ...
def bc_loss(bc_params: _Floats, state: _Floats, action: npt.ArrayLike, *, beta: float = 0.5, hidden: _Hidden = 32,
            actions: int = 3) -> Tuple[float, npt.NDArray[np.float32]]: ...
def bcq_actions(q: _Floats, logits: _Floats, threshold: float = 0.3) -> npt.NDArray[np.int32]: ...
def bcq_q_loss(params: _Floats, bc_params: _Floats, state: _Floats, action: npt.ArrayLike, reward: _Floats,
               next_state: _Floats, done: npt.ArrayLike, discount: _Floats, *, target_params: Optional[_Floats] = None,
               threshold: float = 0.3, hidden: _Hidden = 32, bc_hidden: _Hidden = 32,
               actions: int = 3) -> Tuple[float, npt.NDArray[np.float32], npt.NDArray[np.float32]]: ...
