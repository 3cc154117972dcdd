# Every bad argument raises the documented exception with a one-line
# message; nothing crashes the interpreter.
import os

import numpy as np
import pytest

import maorl
from conftest import cli


def one_line(excinfo):
    message = str(excinfo.value)
    assert message and "\n" not in message, repr(message)
    return message


def test_unknown_layouts():
    for call in (lambda: maorl.GridWorld("v9"), lambda: maorl.dataset("nowhere/map.txt")):
        with pytest.raises(maorl.LayoutError) as e:
            call()
        assert isinstance(e.value, ValueError) and isinstance(e.value, FileNotFoundError)
        assert "built-in layouts are v0 and v1" in one_line(e)


def test_malformed_map_file(tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text("#####\n#S.G#\n#####\n")
    with pytest.raises(ValueError) as e:
        maorl.GridWorld(str(path))
    assert "bad.txt" in one_line(e) and not isinstance(e.value, OSError)


def test_bad_gridworld_arguments():
    env = maorl.GridWorld("v0")
    with pytest.raises(ValueError) as e:
        env.step(0)  # before reset
    one_line(e)
    env.reset(seed=0)
    for action in (3, -1):
        with pytest.raises(ValueError) as e:
            env.step(action)
        assert "not 0" in one_line(e)
    with pytest.raises(ValueError):
        env.step("forward")
    assert env.step(np.int64(2))[4]["pose"]  # numpy integers are fine
    with pytest.raises(ValueError) as e:
        env.reset(options={"pose": (0, 0, 0)})  # a wall
    assert "not a floor cell" in one_line(e)
    with pytest.raises(ValueError) as e:
        env.reset(options={"pose": (30, 2, 0)})
    assert "off the grid" in one_line(e)
    with pytest.raises(ValueError) as e:
        env.reset(options={"start": 1})
    assert "unknown reset option" in one_line(e)
    with pytest.raises(ValueError):
        env.reset(seed=-1)
    for kwargs in ({"reward_mode": "huge"}, {"max_steps": 0}, {"step_penalty": 1e9}, {"render_mode": "human"}):
        with pytest.raises(ValueError) as e:
            maorl.GridWorld("v0", **kwargs)
        one_line(e)


def test_bad_dataset_arguments():
    for kwargs in ({"n_step": 0}, {"n_step": 9}, {"gamma": 0.0}, {"reward_mode": "x"}):
        with pytest.raises(ValueError) as e:
            maorl.dataset("v0", **kwargs)
        one_line(e)


def test_bad_align_arrays():
    rows = maorl.transition_rows(maorl.dataset("v0"))[:200]
    good = rows[:50] + np.float32(0.25)
    cases = [
        (rows[:, :6], good, "shape (N, 7): rows [s0, s1, s2, a, ns0, ns1, ns2]; got (200, 6)"),
        (rows, good[:, :, None], "got (50, 7, 1)"),
        (rows[0], good, "got (7,)"),
        (rows.astype(np.int32), good, "float array"),
        (rows, good.astype(np.complex64), "float array"),
        (rows, np.array([["a"] * 7]), "float array"),
        (rows[:0], good, "no rows"),
        ({"s": rows[:, :3]}, good, "'s', 'a' and 'ns'"),
    ]
    for dataset, rollout, text in cases:
        with pytest.raises(ValueError) as e:
            maorl.align(dataset, rollout)
        assert text in one_line(e)
    for bad in (np.nan, np.inf, -np.inf):
        x = good.copy()
        x[7, 2] = bad
        with pytest.raises(ValueError) as e:
            maorl.align(rows, x)
        assert "rollout row 7, column 2 is not a finite number" in one_line(e)
        y = rows.copy()
        y[3, 5] = bad
        with pytest.raises(ValueError) as e:
            maorl.align(y, good)
        assert "dataset row 3, column 5" in one_line(e)
    for kwargs, text in (({"lengthscale": 0.0}, "lengthscale"), ({"truncate": 1.0}, "truncate"),
                         ({"iterations": 0}, "iterations"), ({"capacity_sum": -1.0}, "capacity_sum"), ({"capacity_sum": 1e-300}, "capacity_sum"),
                         ({"capacity_sum": 1e300}, "capacity_sum"), ({"capacity_sum": np.nan}, "capacity_sum"),
                         ({"lengthscale": np.inf}, "lengthscale"), ({"truncate": -0.5}, "truncate"),
                         ({"rollout_weights": np.ones(3)}, "rollout_weights"),
                         ({"rollout_weights": np.zeros(50)}, "weight"),
                         ({"rollout_weights": np.full(50, np.nan)}, "weight")):
        with pytest.raises(ValueError) as e:
            maorl.align(rows, good, **kwargs)
        assert text in one_line(e)


def test_corrupt_and_missing_snapshots(tmp_path):
    summary = maorl.run(env="v1", agent="online", episodes=1, seed=0, out=tmp_path / "run")
    snap_dir = tmp_path / "run" / "snapshots"
    path = snap_dir / sorted(os.listdir(snap_dir))[-1]
    data = path.read_bytes()
    assert maorl.read_snapshot(path)["state_hash"] == int(summary["state_hash"], 16)
    variants = {
        "truncated": data[: len(data) // 2],
        "flipped": data[:100] + bytes([data[100] ^ 0x40]) + data[101:],
        "header": data[:20] + bytes([data[20] ^ 1]) + data[21:],
        "magic": b"NOTASNAP" + data[8:],
        "empty": b"",
    }
    for name, content in variants.items():
        bad = tmp_path / (name + ".snap")
        bad.write_bytes(content)
        with pytest.raises(ValueError) as e:
            maorl.read_snapshot(bad)
        message = one_line(e)
        assert str(bad) in message
        # the engine's own message, as the CLI prints it
        result = cli("resume", bad, check=False)
        assert result.returncode == 1 and message in result.stderr
        with pytest.raises(ValueError):
            maorl.resume(bad)
    with pytest.raises(FileNotFoundError) as e:
        maorl.read_snapshot(tmp_path / "missing.snap")
    one_line(e)
    with pytest.raises(OSError):
        maorl.verify(tmp_path / "nothing-here")


def test_bad_run_arguments(tmp_path):
    with pytest.raises(ValueError) as e:
        maorl.run(agent="nope", out=tmp_path / "a")
    assert "agent" in one_line(e)
    with pytest.raises(ValueError) as e:
        maorl.run(dqn_nonexistent=1, out=tmp_path / "b")
    one_line(e)
    with pytest.raises(ValueError) as e:
        maorl.run(episodes=-3, out=tmp_path / "c")
    one_line(e)
    with pytest.raises(FileNotFoundError):
        maorl.run(tmp_path / "missing.toml", out=tmp_path / "d")
    maorl.run(env="v1", agent="online", episodes=1, out=tmp_path / "e")
    with pytest.raises(FileExistsError) as e:
        maorl.run(env="v1", agent="online", episodes=1, out=tmp_path / "e")
    assert "already holds a run" in one_line(e)


def test_read_metrics_of_a_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError):
        maorl.read_metrics(tmp_path / "none")


def test_align_converts_any_float_layout_and_never_crashes():
    rows = maorl.transition_rows(maorl.dataset("v1"))
    x = rows[:100].astype(np.float64) + 0.123456789
    p32, _ = maorl.align(rows, x.astype(np.float32), iterations=5)
    for variant in (x, np.asfortranarray(x), x[:, ::-1][:, ::-1], np.ascontiguousarray(x).astype(np.longdouble)):
        p, _ = maorl.align(rows, variant, iterations=5)
        assert np.array_equal(p, p32)  # float64 rows are rounded to float32, as the engine stores them
    p, _ = maorl.align(rows.astype(np.float16), x[::2], iterations=5, rollout_weights=np.arange(1, 51))
    assert p.shape == (len(rows),)
    with pytest.raises(ValueError) as e:
        maorl.align(rows, x, capacity_sum="big")
    assert "capacity_sum must be a number" in one_line(e)


def test_wrong_python_types_are_value_errors_or_type_errors():
    env = maorl.GridWorld("v0")
    for options in ({"pose": ("a", 1, 2)}, {"pose": 5}, {"pose": "abc"}, {"pose": (1, 2)}, [("pose", 1)]):
        with pytest.raises(ValueError) as e:
            env.reset(options=options)
        one_line(e)
    for seed in ("x", 1.5):
        with pytest.raises(ValueError) as e:
            env.reset(seed=seed)
        one_line(e)
    env.reset(seed=np.int64(3))
    with pytest.raises(ValueError) as e:
        maorl.GridWorld("v0", step_penalty="x")
    one_line(e)
    with pytest.raises(TypeError):  # pybind11's argument conversion
        maorl.GridWorld("v0", max_steps="x")
    with pytest.raises(TypeError):
        maorl.dataset("v0", n_step="two")
