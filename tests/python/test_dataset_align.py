# maorl.dataset and maorl.align against the CLI's files, bit for bit, and
# align against a numpy FISTA solution of a small problem.
import gc

import numpy as np
import pytest

import maorl
from conftest import MAP_FILE, cli, cli_values, write_rows_csv


def read_dataset_csv(path):
    data = np.loadtxt(path, delimiter=",", skiprows=1, dtype=np.float64, ndmin=2)
    return {
        "s": data[:, 0:3].astype(np.float32),
        "a": data[:, 3].astype(np.int32),
        "r": data[:, 4].astype(np.float32),
        "ns": data[:, 5:8].astype(np.float32),
        "done": data[:, 8] == 1,
    }


CASES = [
    ("v0", {}, []),
    ("v0", {"include_lava_actions": True}, ["--include-lava-actions"]),
    ("v1", {"n_step": 3, "exclude_lava_neighbours": True}, ["--n-step", 3, "--exclude-lava-neighbours"]),
    ("v0", {"n_step": 1, "deduplicate": False, "reward_mode": "large"}, ["--n-step", 1, "--no-deduplicate", "--reward-mode", "large"]),
    (str(MAP_FILE), {"step_penalty": -0.01, "gamma": 0.9}, ["--step-penalty", -0.01, "--gamma", 0.9]),
]


@pytest.mark.parametrize("layout,kwargs,flags", CASES)
def test_dataset_equals_the_cli_export_row_for_row(tmp_path, layout, kwargs, flags):
    path = tmp_path / "d.csv"
    cli("dataset", "export", "--env", layout, *flags, "--out", path)
    expected = read_dataset_csv(path)
    got = maorl.dataset(layout, **kwargs)
    assert got["s"].dtype == np.float32 and got["s"].shape[1] == 3
    assert got["a"].dtype == np.int32 and got["r"].dtype == np.float32
    assert got["ns"].dtype == np.float32 and got["done"].dtype == np.bool_
    for key in ("s", "a", "r", "ns", "done"):
        assert got[key].shape == expected[key].shape, key
        assert np.array_equal(got[key], expected[key]), key  # bit for bit (no NaN in a dataset)


def test_dataset_arrays_are_zero_copy_views():
    d = maorl.dataset("v0")
    for key in ("s", "a", "r", "ns", "done", "steps"):
        assert not d[key].flags.owndata, key  # a view of the engine's arena
        assert d[key].flags.c_contiguous and d[key].flags.aligned
    # all arrays share one owner, kept alive by the arrays themselves
    assert d["s"].base is d["a"].base
    s = d["s"]
    values = s.copy()  # an owning copy, made while the dict still holds the owner
    del d
    gc.collect()
    # The view alone keeps the arena alive: after the dict is gone it still
    # reads the same rows, and those are the rows of a fresh dataset.
    assert np.array_equal(s, values)
    assert np.array_equal(s, maorl.dataset("v0")["s"])
    assert len(s) > 0 and np.any(s != 0)


def random_rollout(rows, count, seed, noise=0.3):
    rng = np.random.default_rng(seed)
    picked = rows[rng.integers(0, len(rows), count)]
    out = picked + rng.normal(0.0, noise, picked.shape).astype(np.float32)
    out[:, 3] = picked[:, 3]  # actions stay 0, 1, 2; states go off the lattice
    return out.astype(np.float32)


def test_align_equals_the_cli_on_off_lattice_rollouts(tmp_path):
    d = maorl.dataset("v0")
    rows = maorl.transition_rows(d)
    rollout = random_rollout(rows, 300, seed=1)
    assert not np.all(rollout == np.round(rollout))  # off the lattice
    cli("dataset", "export", "--env", "v0", "--out", tmp_path / "d.csv")
    write_rows_csv(tmp_path / "x.csv", rollout)
    for lengthscale, truncate, iterations, capacity in [(0.5, 1e-3, 30, None), (1.0, 1e-2, 7, 500.0)]:
        out = tmp_path / ("p_%g_%d.csv" % (lengthscale, iterations))
        flags = ["--lengthscale", lengthscale, "--truncate", truncate, "--iterations", iterations]
        if capacity is not None:
            flags += ["--capacity-sum", capacity]
        printed = cli_values(cli("align", "--dataset", tmp_path / "d.csv", "--rollout", tmp_path / "x.csv", *flags,
                                 "--out", out).stdout)
        expected = np.loadtxt(out, skiprows=1, dtype=np.float64)
        p, info = maorl.align(rows, rollout, lengthscale=lengthscale, truncate=truncate, iterations=iterations,
                              capacity_sum=capacity)
        assert p.dtype == np.float64 and p.shape == (len(rows),)
        assert np.array_equal(p, expected)  # bit for bit (%.17g round-trips doubles)
        assert info["iterations"] == int(printed["iterations"]) == iterations
        assert info["nonzero_priorities"] == int(printed["nonzero_priorities"])
        assert float(printed["mmd_before"]) == pytest.approx(info["mmd_before"], rel=1e-9)
        assert float(printed["mmd_after"]) == pytest.approx(info["mmd_after"], rel=1e-9)
        # a dataset dict is accepted as well as rows
        p2, _ = maorl.align(d, rollout, lengthscale=lengthscale, truncate=truncate, iterations=iterations,
                            capacity_sum=capacity)
        assert np.array_equal(p, p2)


def test_cli_and_python_align_share_their_defaults(tmp_path):
    # Without flags both must give the run's kernel (lengthscale 0.5, truncation 1e-3) and the same
    # 100 iterations; the CLI once defaulted to lengthscale 1.
    d = maorl.dataset("v0")
    rows = maorl.transition_rows(d)
    rollout = random_rollout(rows, 200, seed=2)
    cli("dataset", "export", "--env", "v0", "--out", tmp_path / "d.csv")
    write_rows_csv(tmp_path / "x.csv", rollout)
    printed = cli_values(cli("align", "--dataset", tmp_path / "d.csv", "--rollout", tmp_path / "x.csv",
                             "--out", tmp_path / "p.csv").stdout)
    p, info = maorl.align(rows, rollout)
    assert np.array_equal(p, np.loadtxt(tmp_path / "p.csv", skiprows=1, dtype=np.float64))
    assert info["iterations"] == int(printed["iterations"]) == 100
    lengthscale_one, _ = maorl.align(rows, rollout, lengthscale=1.0)
    assert not np.array_equal(p, lengthscale_one)  # the comparison can tell the two kernels apart


def _kernel(a, b, lengthscale, truncate):
    a = a.astype(np.float64)
    b = b.astype(np.float64)
    d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    k = np.exp(-d2 / (2.0 * lengthscale * lengthscale))
    k[k < truncate] = 0.0
    return k


def _simplex_projection(v, total):
    u = np.sort(v)[::-1]
    css = np.cumsum(u) - total
    index = np.arange(1, len(v) + 1)
    cond = u - css / index > 0
    rho = index[cond][-1]
    return np.maximum(v - css[cond][-1] / rho, 0.0)


def _fista(K, b, project, p0, iterations):
    step = 1.0 / (2.0 * np.linalg.eigvalsh(K).max())
    p, z, t = p0.copy(), p0.copy(), 1.0
    for _ in range(iterations):
        nxt = project(z - step * (2.0 * K @ z - 2.0 * b))
        t_next = (1.0 + np.sqrt(1.0 + 4.0 * t * t)) / 2.0
        z = nxt + (t - 1.0) / t_next * (nxt - p)
        p, t = nxt, t_next
    return p


@pytest.mark.parametrize("truncate", [0.0, 1e-3])
def test_align_reaches_the_fista_optimum_of_a_small_problem(truncate):
    # min p^T K p - 2 b^T p  s.t. p >= 0, sum p = C; K = K_YY, b = K_XY^T 1,
    # Y 40 dataset rows, X 25 off-lattice rollout rows.
    #
    # C is the sum of the optimum over p >= 0 alone, so the sum constraint's
    # multiplier is zero. (With a binding sum constraint the gradient on the
    # support is a nonzero constant at the optimum; Adam divides it out per
    # coordinate and the projection removes the resulting uniform step, so
    # the engine's PGD-Adam stops a few percent above the optimum: measured
    # 5.6% with C = M after 10^5 iterations. That is the engine's optimizer,
    # not this binding; see docs/python.md.)
    rows = maorl.transition_rows(maorl.dataset("v0"))
    rng = np.random.default_rng(0)
    Y = rows[rng.choice(len(rows), 40, replace=False)]
    X = random_rollout(Y, 25, seed=2)
    lengthscale = 0.5
    K = _kernel(Y, Y, lengthscale, truncate)
    b = _kernel(X, Y, lengthscale, truncate).T @ np.ones(len(X))
    const = np.ones(len(X)) @ _kernel(X, X, lengthscale, truncate) @ np.ones(len(X))
    nonneg = _fista(K, b, lambda v: np.maximum(v, 0.0), np.ones(len(Y)), 20000)
    C = float(nonneg.sum())
    best = _fista(K, b, lambda v: _simplex_projection(v, C), np.full(len(Y), C / len(Y)), 20000)

    def objective(p):
        return p @ K @ p - 2.0 * b @ p + const  # the MMD of Eq. 4.1 (>= 0)

    p, info = maorl.align(Y, X, lengthscale=lengthscale, truncate=truncate, iterations=5000, capacity_sum=C)
    assert p.sum() == pytest.approx(C, rel=1e-12) and p.min() >= 0.0
    assert objective(p) <= objective(best) * 1.01
    assert np.abs(p - best).sum() <= 0.01 * np.abs(best).sum()
    # and the uniform start is far from it
    assert objective(np.full(len(Y), C / len(Y))) > objective(best) * 1.05
    assert info["iterations"] == 5000


@pytest.mark.parametrize("truncate", [0.0, 1e-3])
def test_solve_reaches_the_optimum_where_the_sum_constraint_binds(truncate):
    # C = M: the constraint binds, projected Adam stops short (above), and
    # optimizer="solve" (FISTA in the engine) must reach numpy's FISTA optimum.
    rows = maorl.transition_rows(maorl.dataset("v0"))
    rng = np.random.default_rng(1)
    Y = rows[rng.choice(len(rows), 40, replace=False)]
    X = random_rollout(Y, 25, seed=3)
    lengthscale = 0.5
    K = _kernel(Y, Y, lengthscale, truncate)
    b = _kernel(X, Y, lengthscale, truncate).T @ np.ones(len(X))
    const = np.ones(len(X)) @ _kernel(X, X, lengthscale, truncate) @ np.ones(len(X))
    C = float(len(Y))
    best = _fista(K, b, lambda v: _simplex_projection(v, C), np.full(len(Y), C / len(Y)), 20000)

    def objective(p):
        return p @ K @ p - 2.0 * b @ p + const

    p, info = maorl.align(Y, X, lengthscale=lengthscale, truncate=truncate, iterations=20000, capacity_sum=C,
                          optimizer="solve", tolerance=1e-12)
    assert p.sum() == pytest.approx(C, rel=1e-12) and p.min() >= 0.0
    assert objective(p) <= objective(best) * (1 + 1e-4)
    adam, _ = maorl.align(Y, X, lengthscale=lengthscale, truncate=truncate, iterations=2000, capacity_sum=C,
                          optimizer="adam")
    assert objective(adam) > objective(p)
    with pytest.raises(ValueError, match="optimizer"):
        maorl.align(Y, X, optimizer="newton")


def test_cli_align_refuses_nan_rows_with_a_clear_message(tmp_path):
    cli("dataset", "export", "--env", "v0", "--out", tmp_path / "d.csv")
    with open(tmp_path / "x.csv", "w") as f:
        f.write("s0,s1,s2,a,r,ns0,ns1,ns2,done\n-3.5,-8.25,0.1,2,0,-2.5,-8,-1,0\n-3,-8,nan,2,0,-2,-8,-1,0\n")
    result = cli("align", "--dataset", tmp_path / "d.csv", "--rollout", tmp_path / "x.csv", "--out", tmp_path / "p.csv",
                 check=False)
    assert result.returncode == 1
    assert "line 3, column 3" in result.stderr and "non-finite" in result.stderr
    assert result.stderr.count("\n") == 1
