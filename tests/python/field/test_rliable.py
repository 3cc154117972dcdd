"""The engine's sweep statistics (harness/report/stats.cpp, driven through
tests/stats_probe) against rliable 1.2.0 itself: rliable.metrics.aggregate_iqm,
rliable.metrics.probability_of_improvement and the stratified-bootstrap
intervals of rliable.library.

Point estimates. P(X > Y) is an exact rational (the Mann-Whitney U over
n_x n_y) and both sides round it once, so it must be bit-for-bit equal. The
IQM is bit-for-bit equal whenever every partial sum of the middle half is
exact in binary floating point (integer, dyadic and 0/1 scores, any ties):
there a wrong trimming convention or cut size is the only way to differ. On
other scores (last-50 success shares k/50, returns with decimals) the two
sum the same middle half in different orders: scipy's trim_mean adds it in
the order np.partition leaves it, with numpy's pairwise summation, the
engine in ascending order. There they may differ by summation rounding only,
bounded by 2 (m - 1) eps sum|x_i| / m for m middle values (the classical
bound of either order's error, twice); the test asserts that bound, which is
thousands of times smaller than any trimming error, and that some inputs
still come out bit-for-bit.

Intervals. The engine draws its 5000 resamples from its own generator and
rliable from numpy's global one, so their percentile intervals can only
agree to Monte-Carlo error. An endpoint is the q-quantile (q = 0.025,
0.975) of R bootstrap estimates; at the true bootstrap distribution F its
level F(endpoint) has standard error sqrt(q (1 - q) / R) whatever F looks
like (also for the step-shaped F of a few seeds). So the engine's endpoint
(R1 = 5000) must lie between the (q - d)- and (q + d)-quantiles of rliable's
own R2 resampled estimates, d = Z sqrt(q (1 - q) (1 / R1 + 1 / R2)), Z = 4.5:
a false failure has probability about 7e-6 per endpoint, and since both
generators are seeded the outcome is the same on every run. For q = 0.025
that is d = 0.0104 (R2 = 50000, the IQM): an interval of the wrong coverage
(90% puts the end at q = 0.05) or resamples of the wrong size falls outside.
"""
import math
import os
import subprocess

import numpy as np
import pytest
from rliable import library, metrics

PROBE = os.environ["MAORL_STATS_PROBE"]
R_ENGINE = 5000  # harness/report/stats.h kBootstrapResamples, the sweep tables' count
Z = 4.5
EPS = np.finfo(np.float64).eps


def probe(*args):
    out = subprocess.run([PROBE, *map(str, args)], check=True, capture_output=True, text=True).stdout
    return out.split("\n")[:-1]


def numbers(values):
    return [repr(float(v)) for v in np.ravel(values)]


def engine_iqm(values):
    return float(probe("iqm", *numbers(values))[0])


def engine_bootstrap(*args):
    lines = probe(*args)
    estimates = np.array([float(v) for v in lines[:-1]])
    tag, low, high = lines[-1].split()
    assert tag == "interval"
    return estimates, float(low), float(high)


def rliable_iqm(matrix):
    return float(metrics.aggregate_iqm(matrix))


def iqm_of(s):
    return np.array([metrics.aggregate_iqm(s)])


def improvement_of(x, y):
    return np.array([metrics.probability_of_improvement(x, y)])


def last50_shares(rng, n, p):
    """Per-seed last-50 greedy success shares k/50, as the sweep tables hold them."""
    return rng.binomial(50, p, n) / 50.0


def last50_returns(rng, n, p):
    """Per-seed mean of the last 50 greedy returns: misses return -8.82, goals 0.5 .. 3.5 (6 decimals)."""
    goals = rng.binomial(50, p, n)
    return np.array([(np.round(rng.uniform(0.5, 3.5, g), 6).sum() - 8.82 * (50 - g)) / 50 for g in goals])


def exact_matrices():
    """Score matrices whose middle-half sums are exact: equality must be bit for bit."""
    rng = np.random.default_rng(31)
    out = [
        np.array([[0.0], [1.0], [1.0], [0.0], [1.0], [1.0], [0.0]]),           # 7 seeds of 0/1 success, ties
        np.full((7, 1), 0.5),                                                  # all tied
        np.array([[3.0], [3.0], [3.0], [-1.0], [8.0], [3.0], [3.0], [2.0]]),  # ties across the cuts
        rng.integers(-20, 21, (20, 1)).astype(float),                         # 20 seeds, integer returns
        rng.integers(0, 65, (10, 1)) / 64.0,                                  # success shares over 64 evaluations
        rng.integers(0, 9, (9, 3)) / 8.0,                                     # 3 tasks (aggregate_iqm flattens)
        rng.integers(0, 3, (40, 1)).astype(float),                            # heavy ties, n with a remainder
        np.array([[1.0]]), np.array([[2.0], [5.0]]), np.array([[4.0], [1.0], [2.0]]),  # n = 1, 2, 3: nothing cut
    ]
    for n in range(4, 30):
        out.append(rng.integers(0, 17, (n, 1)) / 16.0)
    return out


@pytest.mark.parametrize("index", range(len(exact_matrices())))
def test_iqm_equals_aggregate_iqm_bit_for_bit_on_exactly_summable_scores(index):
    matrix = exact_matrices()[index]
    assert engine_iqm(matrix) == rliable_iqm(matrix)


def test_iqm_on_sweep_scores_differs_from_aggregate_iqm_by_summation_rounding_only():
    rng = np.random.default_rng(5)
    equal = 0
    cases = 0
    for n in (7, 10, 20, 37):
        for p in (0.0, 0.1, 0.5, 0.9):
            for values in (last50_shares(rng, n, p), last50_returns(rng, n, p), rng.normal(0, 3, n)):
                ours, theirs = engine_iqm(values), rliable_iqm(values[:, None])
                middle = np.sort(values)[int(0.25 * n):n - int(0.25 * n)]
                bound = 2 * (len(middle) - 1) * EPS * np.abs(middle).sum() / len(middle)
                assert abs(ours - theirs) <= bound, (n, p, ours, theirs, bound)
                # A trimming error (one value more or less cut) is at least this large here.
                assert bound < 1e-3 * max(np.ptp(middle), 1e-300) or np.ptp(middle) == 0
                equal += ours == theirs
                cases += 1
    # Both orders often round alike (40 of these 48 cases; the rest differ by one unit in the last place of the largest score).
    assert 0 < equal <= cases, (equal, cases)


def improvement_pairs():
    rng = np.random.default_rng(11)
    x7, y7 = last50_shares(rng, 7, 0.6), last50_shares(rng, 7, 0.4)
    return [
        (x7, y7),                                                          # the sweep's 7 seeds
        (x7, x7.copy()),                                                   # identical samples: rliable's 0.5 branch
        (np.array([1.0, 1.0, 0.0, 1.0, 0.0]), np.array([0.0, 1.0, 0.0])),  # ties, unequal sizes
        (np.zeros(6), np.zeros(4)),                                        # all tied, not identical arrays
        (last50_returns(rng, 20, 0.8), last50_returns(rng, 20, 0.7)),      # 20 held-out seeds
        (np.arange(5.0), np.arange(5.0) + 10),                             # P = 0
        (np.arange(5.0) + 10, np.arange(5.0)),                             # P = 1
    ]


@pytest.mark.parametrize("index", range(len(improvement_pairs())))
def test_probability_of_improvement_equals_rliable_bit_for_bit(index):
    x, y = improvement_pairs()[index]
    ours = float(probe("improve", ",".join(numbers(x)), ",".join(numbers(y)))[0])
    assert ours == float(metrics.probability_of_improvement(x[:, None], y[:, None]))


def band(reference, q, r_engine, r_reference):
    """The (q - d)- and (q + d)-quantiles of the reference estimates (module docstring)."""
    d = Z * math.sqrt(q * (1 - q) * (1 / r_engine + 1 / r_reference))
    return np.quantile(reference, max(q - d, 0.0)), np.quantile(reference, min(q + d, 1.0))


def check_interval(ours_low, ours_high, reference, r_reference, rliable_interval=None):
    if rliable_interval is not None:
        # rliable's interval is the percentile interval of the very estimates drawn here (same numpy seed).
        assert np.allclose(rliable_interval, np.percentile(reference, [2.5, 97.5]), rtol=0, atol=1e-12)
    for value, q in ((ours_low, 0.025), (ours_high, 0.975)):
        low, high = band(reference, q, R_ENGINE, r_reference)
        assert low <= value <= high, (q, value, low, high, rliable_interval)


def iqm_samples():
    rng = np.random.default_rng(23)
    return [
        last50_shares(rng, 7, 0.65),         # a sweep cell: 7 seeds' last-50 success shares
        last50_returns(rng, 7, 0.5),         # its last-50 returns
        last50_shares(rng, 20, 0.8),         # the README's 20 held-out seeds
        np.array([0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0]),  # 0/1 with ties
        rng.lognormal(0, 1, 12),             # skewed: a mean instead of the IQM would show
    ]


@pytest.mark.parametrize("index", range(len(iqm_samples())))
def test_iqm_interval_agrees_with_rliable_stratified_bootstrap(index):
    values = iqm_samples()[index]
    matrix = values[:, None]
    _, ours_low, ours_high = engine_bootstrap("boot-iqm", R_ENGINE, *numbers(values))
    r_reference = 50000  # rliable's default reps
    np.random.seed(1000 + index)
    points, intervals = library.get_interval_estimates({"x": matrix}, iqm_of, reps=r_reference)
    np.random.seed(1000 + index)
    reference = library.StratifiedBootstrap(matrix).apply(iqm_of, reps=r_reference)[:, 0]
    assert points["x"][0] == rliable_iqm(matrix)
    check_interval(ours_low, ours_high, reference, r_reference, intervals["x"][:, 0])


@pytest.mark.parametrize("index", [0, 2, 4])
def test_improvement_interval_agrees_with_rliable_independent_bootstrap(index):
    x, y = improvement_pairs()[index]
    _, ours_low, ours_high = engine_bootstrap("boot-improve", R_ENGINE, ",".join(numbers(x)), ",".join(numbers(y)))
    # rliable's P(X > Y) runs scipy's Mann-Whitney test per resample (about 1 ms), so fewer
    # resamples than for the IQM; the band widens accordingly (d = 0.0121 at q = 0.025).
    # The resamples are those of get_interval_estimates({"xy": (x, y)}, ...), whose interval is their
    # percentile interval (test_iqm_interval_* checks that for the IQM); drawing them once halves the time.
    r_reference = 10000
    np.random.seed(2000 + index)
    reference = library.StratifiedIndependentBootstrap(x[:, None], y[:, None]).apply(improvement_of,
                                                                                     reps=r_reference)[:, 0]
    check_interval(ours_low, ours_high, reference, r_reference)


def test_the_band_is_narrow_enough_to_tell_a_90_percent_interval():
    """The tolerance is not vacuous: on a sweep cell the 5% quantile of rliable's
    estimates (a 90% interval's end) lies outside the band of the 2.5% one."""
    values = iqm_samples()[2]
    np.random.seed(7)
    reference = library.StratifiedBootstrap(values[:, None]).apply(iqm_of, reps=50000)[:, 0]
    low, high = band(reference, 0.025, R_ENGINE, 50000)
    assert not low <= np.quantile(reference, 0.05) <= high


def write_fake_run(directory, rng, goal_share):
    """A run folder as `maorl sweep --aggregate-only` reads it; returns its last-50 (return, success) scores."""
    directory.mkdir(parents=True)
    returns, goals = [], []
    with open(directory / "metrics.csv", "w") as f:
        f.write("episode,steps,greedy_return,greedy_length,greedy_reason,greedy_distance,explore_return,wall_seconds\n")
        for episode in range(1, 61):
            goal = bool(rng.random() < goal_share)
            value = round(float(rng.uniform(0.5, 3.5)), 6) if goal else -8.82
            returns.append(value)
            goals.append(goal)
            f.write(f"{episode},10,{value:.6f},20,{'goal' if goal else 'truncated'},{0 if goal else 7},0.5,0.1\n")
    (directory / "summary.json").write_text(
        '{"state_hash": "0x0123456789abcdef", "final_greedy_return": 0.0, "greedy_success_rate_last50": 0.5, '
        '"explore_success_rate_last50": 0.5, "train_success_rate_last50": 0.5, "first_greedy_success_episode": 3, '
        '"wall_seconds": 1.0}\n')
    return float(np.mean(returns[-50:])), float(np.mean(goals[-50:]))


def test_sweep_tables_agree_with_rliable(tmp_path):
    """The sweep's own table.csv and improvement.csv (7 seeds a cell, printed to 6 decimals)
    against rliable on the same per-seed last-50 scores: the points to the printed precision,
    the intervals within the band above widened by that precision."""
    import csv

    rng = np.random.default_rng(17)
    scores = {}
    for agent, share in (("online", 0.7), ("offline", 0.2)):
        runs = [write_fake_run(tmp_path / "runs" / f"v1-{agent}-seed{seed}", rng, share * (1 + seed % 3) / 2)
                for seed in range(7)]
        scores[agent] = {"return": np.array([r for r, _ in runs]), "success": np.array([s for _, s in runs])}
    subprocess.run([os.environ["MAORL_BIN"], "sweep", "--envs", "v1", "--agents", "online,offline", "--seeds", "0-6",
                    "--aggregate-only", "--out", str(tmp_path)], check=True, capture_output=True)
    printed = 5e-7 + 1e-12
    with open(tmp_path / "table.csv") as f:
        table = {row["agent"]: row for row in csv.DictReader(f)}
    for agent, by_score in scores.items():
        for name, values in by_score.items():
            row = table[agent]
            assert abs(float(row[f"iqm_last50_{name}"]) - rliable_iqm(values[:, None])) <= printed
            np.random.seed(3000)
            reference = library.StratifiedBootstrap(values[:, None]).apply(iqm_of, reps=50000)[:, 0]
            for column, q in ((f"iqm_last50_{name}_ci_low", 0.025), (f"iqm_last50_{name}_ci_high", 0.975)):
                low, high = band(reference, q, R_ENGINE, 50000)
                assert low - printed <= float(row[column]) <= high + printed, (agent, column)
    with open(tmp_path / "improvement.csv") as f:
        improvement = list(csv.DictReader(f))
    assert improvement
    for row in improvement:
        name = row["score"].replace("last50_", "")
        x, y = scores[row["agent_x"]][name], scores[row["agent_y"]][name]
        assert abs(float(row["p_improve"]) - metrics.probability_of_improvement(x[:, None], y[:, None])) <= printed
        if row["agent_x"] != "online":
            continue  # the reversed pair's interval is 1 minus this one's; rliable's P(X > Y) resamples are slow
        np.random.seed(4000)
        reference = library.StratifiedIndependentBootstrap(x[:, None], y[:, None]).apply(improvement_of, reps=10000)[:, 0]
        for column, q in (("ci_low", 0.025), ("ci_high", 0.975)):
            low, high = band(reference, q, R_ENGINE, 10000)
            assert low - printed <= float(row[column]) <= high + printed, (row, column)
