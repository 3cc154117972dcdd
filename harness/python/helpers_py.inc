R"PYSRC(
# Python half of the maorl module (harness/python/helpers_py.inc, embedded in
# the extension): Gymnasium-style spaces, the GridWorld docstring, the
# metrics.csv reader. The gymnasium.Env is maorl.gym (harness/python/maorl/gym.py).
import csv as _csv
import os as _os

try:
    import numpy as _np
except ImportError as _error:
    import sys as _sys
    raise ImportError(
        "maorl needs numpy, which this interpreter (%s) does not have. The module is built for "
        "/usr/bin/python3 with Debian's python3-numpy (docs/python.md): run it with /usr/bin/python3, "
        "or configure with -DPython3_EXECUTABLE=%s and install numpy there" % (_sys.executable, _sys.executable)
    ) from _error


class LayoutError(FileNotFoundError, ValueError):
    """An unknown layout: neither 'v0', 'v1' nor an existing map file (both a ValueError and a FileNotFoundError)."""

    __module__ = "maorl"


class Discrete:
    """The set {start, ..., start + n - 1}, like gymnasium.spaces.Discrete."""

    def __init__(self, n, start=0):
        self.n = int(n)
        self.start = int(start)
        self.shape = ()
        self.dtype = _np.dtype(_np.int64)

    def sample(self, rng=None):
        rng = _np.random.default_rng() if rng is None else rng
        return int(self.start + rng.integers(self.n))

    def contains(self, x):
        try:
            v = int(x)
        except (TypeError, ValueError):
            return False
        return v == x and self.start <= v < self.start + self.n

    __contains__ = contains

    def __eq__(self, other):
        return isinstance(other, Discrete) and other.n == self.n and other.start == self.start

    def __repr__(self):
        return "Discrete(%d)" % self.n if self.start == 0 else "Discrete(%d, start=%d)" % (self.n, self.start)


class Box:
    """A box [low, high] in R^shape, like gymnasium.spaces.Box."""

    def __init__(self, low, high, shape=None, dtype=_np.float32):
        self.dtype = _np.dtype(dtype)
        self.shape = tuple(shape) if shape is not None else _np.shape(low)
        self.low = _np.broadcast_to(_np.asarray(low, dtype=self.dtype), self.shape).copy()
        self.high = _np.broadcast_to(_np.asarray(high, dtype=self.dtype), self.shape).copy()

    def sample(self, rng=None):
        rng = _np.random.default_rng() if rng is None else rng
        return rng.uniform(self.low, self.high).astype(self.dtype)

    def contains(self, x):
        x = _np.asarray(x)
        return x.shape == self.shape and bool(_np.all(x >= self.low)) and bool(_np.all(x <= self.high))

    __contains__ = contains

    def __eq__(self, other):
        return (isinstance(other, Box) and other.shape == self.shape and _np.array_equal(other.low, self.low)
                and _np.array_equal(other.high, self.high))

    def __repr__(self):
        return "Box(%s, %s, %s, %s)" % (self.low.tolist(), self.high.tolist(), self.shape, self.dtype)


GRIDWORLD_DOC = """GridWorld-v0 / v1 of the MAORL report (MiniGrid semantics), stepped by the C++ engine.

## Description

A 21 x 21 grid with walls, lava and one goal. The agent starts on the layout's start
cell facing a random direction and must reach the goal without stepping on lava.
The dynamics, rewards and seeding are the engine's own (env/gridworld.h), so an episode
from Python equals the C++ one step for step (`maorl env transitions` is the table).

## Action Space

`Discrete(3)`:

| Num | Action       |
|-----|--------------|
| 0   | rotate left  |
| 1   | rotate right |
| 2   | forward      |

## Observation Space

`Box([-10, -10, -1], [10, 10, 2], (3,), float32)`: `[x - 10, y - 10, dir - 1]`, with
directions 0 east (+x), 1 south (+y), 2 west (-x), 3 north (-y).

## Rewards

Reward on arrival (report Appendix C): small mode goal +3.528, lava -1.764, others 0;
large mode goal +21.168, lava -21.168, floor and wall -0.12. A step penalty is added to
every step (-0.005 on v0 in small mode, else 0); a wall penalty when forward bumps
into a wall (0 by default). See docs/environment.md.

## Starting State

The layout's start cell, direction uniform over {0, 1, 2, 3} from the engine's
generator: `reset(seed=s)` seeds it as `maorl run --seed s` seeds its training
environment. `reset(options={"pose": (x, y, dir)})` starts from any floor pose.

## Episode End

- Termination: the agent arrives on the goal or on lava (`info["reason"]`).
- Truncation: `max_steps` steps (default 4 * 21 * 21 = 1764).

## Arguments

```python
maorl.GridWorld(layout="v0", *, reward_mode="small", step_penalty=None,
                wall_penalty=0.0, max_steps=1764, render_mode=None)
```

`layout`: "v0", "v1" or the path of a text map (docs/environment.md). `render()` returns
the map as text with the agent drawn as >, v, <, ^ (render_mode "ansi").
An unknown layout raises maorl.LayoutError (a ValueError and a FileNotFoundError), a bad
setting or a malformed map file ValueError. step() after the episode ended raises ValueError:
call reset().
"""


def transition_rows(dataset):
    """(M, 7) float32 rows [s0, s1, s2, a, ns0, ns1, ns2] of a dict with 's', 'a', 'ns' (as maorl.dataset returns)."""
    s = _np.asarray(dataset["s"], dtype=_np.float32)
    a = _np.asarray(dataset["a"], dtype=_np.float32)
    ns = _np.asarray(dataset["ns"], dtype=_np.float32)
    if s.ndim != 2 or s.shape[1] != 3 or ns.shape != s.shape or a.shape != (s.shape[0],):
        raise ValueError("transition_rows: 's' and 'ns' must be (M, 3) and 'a' (M,), got %s, %s, %s"
                         % (s.shape, ns.shape, a.shape))
    return _np.concatenate([s, a[:, None], ns], axis=1)


def unpack_lower_triangle(packed):
    """(D, D) symmetric matrix from its lower triangle packed by rows (D(D+1)/2 values)."""
    n = packed.shape[0]
    d = int(round((_np.sqrt(8 * n + 1) - 1) / 2))
    if d * (d + 1) // 2 != n:
        raise ValueError("%d values are not a packed triangle" % n)
    rows, cols = _np.tril_indices(d)
    out = _np.empty((d, d), dtype=packed.dtype)
    out[rows, cols] = packed
    out[cols, rows] = packed
    return out


_METRICS_TEXT = {"train_reason", "greedy_reason", "explore_reason"}


def read_metrics(run_dir):
    """read_metrics(run_dir) -> numpy structured array (a pandas DataFrame when pandas is importable)

    One record per training episode from run_dir/metrics.csv (columns in README.md). Reasons
    are strings, state_hash is uint64, integer columns int64, the rest float64.
    """
    path = _os.path.join(_os.fspath(run_dir), "metrics.csv")
    if not _os.path.exists(path):
        raise FileNotFoundError("cannot open '%s': No such file or directory" % path)
    with open(path, newline="") as f:
        rows = list(_csv.reader(f))
    if not rows:
        raise ValueError("'%s' is empty (no header)" % path)
    header, body = rows[0], rows[1:]
    for i, r in enumerate(body):
        if len(r) != len(header):
            raise ValueError("'%s' line %d has %d columns, the header %d" % (path, i + 2, len(r), len(header)))
    columns = list(zip(*body)) if body else [()] * len(header)
    fields, data = [], []
    for name, values in zip(header, columns):
        if name in _METRICS_TEXT:
            width = max([len(v) for v in values] + [1])
            fields.append((name, "U%d" % width))
            data.append(list(values))
        elif name == "state_hash":
            fields.append((name, _np.uint64))
            data.append([int(v, 16) for v in values])
        else:
            try:
                ints = [int(v) for v in values]
                fields.append((name, _np.int64))
                data.append(ints)
            except ValueError:
                fields.append((name, _np.float64))
                data.append([float(v) for v in values])
    out = _np.empty(len(body), dtype=fields)
    for (name, _), values in zip(fields, data):
        out[name] = values
    try:
        import pandas
    except ImportError:
        return out
    return pandas.DataFrame.from_records(out)

)PYSRC"
