#!/usr/bin/env python3
"""Cross-checks harness/report/stats.cpp (the sweep's rliable-style statistics)
against an independent numpy computation.

  1. IQM and P(X > Y) point estimates against scipy's trim_mean formula and
     the pairwise definition, on fixed arrays with odd n and ties, plus
     hand-computed values that a wrong trimming convention would miss.
  2. The bootstrap: the engine's generator (core/rng.h: SplitMix64 seeding,
     xoshiro256**, Lemire's bounded integers) reimplemented here from the
     stream seed the probe prints, so the resample indices must agree
     bit-for-bit and the resampled statistics and intervals to rounding.
  3. Statistical sanity: the interval holds the point estimate, shrinks with
     n, and has zero width on a constant sample.
  4. End to end: `maorl sweep --aggregate-only` over fake run folders writes
     the same IQMs, intervals and P(X > Y) into table.csv and improvement.csv.
  5. The performance profile (fraction of runs above tau, its bootstrap band)
     against numpy, from the probe and end to end from `maorl figures`, whose
     interval plot must print exactly table.csv's IQM and interval.

usage: test_harness_stats.py STATS_PROBE MAORL
Exits 77 (ctest's skip code here) when numpy is not installed.
"""
import csv
import os
import subprocess
import sys
import tempfile

try:
    import numpy as np
except ImportError:
    print("SKIP: python3-numpy is not installed; `bash scripts/install-deps.sh` installs it")
    sys.exit(77)

MASK = (1 << 64) - 1
PROBE = ""
MAORL = ""
FAILURES = []


def check(condition, message):
    if not condition:
        FAILURES.append(message)
        print("FAIL: " + message)


def probe(*args):
    out = subprocess.run([PROBE, *map(str, args)], check=True, capture_output=True, text=True).stdout
    return out.split("\n")[:-1]


def text(x):
    return repr(float(x))


# --- core/rng.h, reimplemented -------------------------------------------------

def splitmix64_next(state):
    state = (state + 0x9E3779B97F4A7C15) & MASK
    z = state
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return state, z ^ (z >> 31)


def rotl(x, k):
    return ((x << k) | (x >> (64 - k))) & MASK


class Rng:
    def __init__(self, seed):
        self.s = []
        state = seed
        for _ in range(4):
            state, word = splitmix64_next(state)
            self.s.append(word)

    def next_u64(self):
        s = self.s
        result = (rotl((s[1] * 5) & MASK, 7) * 9) & MASK
        t = (s[1] << 17) & MASK
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = rotl(s[3], 45)
        return result

    def uniform(self, bound):
        m = self.next_u64() * bound
        low = m & MASK
        if low < bound:
            threshold = ((1 << 64) - bound) % bound
            while low < threshold:
                m = self.next_u64() * bound
                low = m & MASK
        return m >> 64


# --- the numpy / scipy side ----------------------------------------------------

def trim_mean(a, proportion):
    """scipy.stats.trim_mean, as scipy writes it."""
    a = np.asarray(a, dtype=float)
    n = a.size
    lowercut = int(proportion * n)
    uppercut = n - lowercut
    part = np.partition(a, (lowercut, uppercut - 1))
    return float(np.mean(part[lowercut:uppercut]))


def improvement(x, y):
    x = np.asarray(x, dtype=float)[:, None]
    y = np.asarray(y, dtype=float)[None, :]
    return float(np.mean((x > y) + 0.5 * (x == y)))


def resample(rng, values):
    return [values[rng.uniform(len(values))] for _ in range(len(values))]


def boot_iqm(stream_seed, x, reps):
    rng = Rng(stream_seed)
    return np.array([trim_mean(resample(rng, x), 0.25) for _ in range(reps)])


def boot_improve(stream_seed, x, y, reps):
    rng = Rng(stream_seed)
    out = []
    for _ in range(reps):
        rx = resample(rng, x)
        ry = resample(rng, y)
        out.append(improvement(rx, ry))
    return np.array(out)


def boot_profile(stream_seed, x, taus, reps):
    """rliable's run-score distribution, resampled: per resample, mean(run > tau) for every tau."""
    rng = Rng(stream_seed)
    return np.array([np.mean(np.asarray(resample(rng, x))[:, None] > taus[None, :], axis=0) for _ in range(reps)])


def check_profile(stream_seed, values, rows, reps, label, tolerance):
    """rows: one (tau, fraction, low, high) per step, as the probe or profile_*.csv gives them."""
    values = np.asarray(values, dtype=float)
    rows = np.asarray(rows, dtype=float)
    taus = np.unique(values)
    check(rows.shape == (taus.size, 4), f"{label}: {rows.shape} steps, numpy has {taus.size} distinct scores")
    if rows.shape != (taus.size, 4):
        return
    check(np.allclose(rows[:, 0], taus, rtol=0, atol=tolerance), f"{label}: steps {rows[:, 0]} vs numpy {taus}")
    want = np.array([np.mean(values > t) for t in taus])
    check(np.allclose(rows[:, 1], want, rtol=0, atol=tolerance), f"{label}: fractions {rows[:, 1]} vs numpy {want}")
    lo, hi = np.percentile(boot_profile(stream_seed, list(values), taus, reps), [2.5, 97.5], axis=0)
    check(np.allclose(rows[:, 2], lo, rtol=0, atol=tolerance) and np.allclose(rows[:, 3], hi, rtol=0, atol=tolerance),
          f"{label}: band low {rows[:, 2]} high {rows[:, 3]} vs numpy {lo} {hi}")
    check(np.all(np.diff(rows[:, 1]) <= 0), f"{label}: the profile increases somewhere: {rows[:, 1]}")
    check(np.all(rows[:, 2] <= rows[:, 1]) and np.all(rows[:, 1] <= rows[:, 3]), f"{label}: the band misses the profile")


def check_profiles(stream_seed):
    for values in FIXED:
        rows = [[float(v) for v in line.split()] for line in probe("profile", 2000, *map(text, values))]
        check_profile(stream_seed, values, rows, 2000, f"profile of {values}", 1e-12)


def parse_estimates(lines):
    estimates = np.array([float(v) for v in lines[:-1]])
    word, low, high = lines[-1].split()
    assert word == "interval"
    return estimates, float(low), float(high)


def close(a, b, tolerance=1e-12):
    return abs(a - b) <= tolerance * max(1.0, abs(a), abs(b))


# --- the checks ----------------------------------------------------------------

FIXED = [
    [3.0],
    [2.0, -1.0],
    [1.0, 2.0, 3.0],
    [4.0, 1.0, 3.0, 2.0],
    [1.0, 2.0, 3.0, 4.0, 5.0],
    [0.0, 0.0, 0.0, 1.0, 1.0, 1.0],
    [0.1, 0.7, 0.7, 0.2, 0.9, 0.0, 0.4],
    [-8.82, -8.82, -8.82, 3.35, -8.82, 3.36, -8.82, 3.34, -8.82],
    [0.02 * k for k in (0, 0, 0, 0, 50, 50, 49, 3, 0, 1, 0, 48, 50, 0, 0, 2, 0, 0, 50, 0)],
]


def check_point_estimates():
    # Hand-computed: floor(n/4) values are cut at each end (n = 6, 7 cut one,
    # which a rounding or ceiling convention would get wrong).
    hand = [([1, 2, 3, 4, 5], 3.0), ([10, 1, 2, 3], 2.5), ([1, 2, 3, 4, 5, 6, 7], 4.0),
            ([0, 0, 0, 1, 1, 1], 0.5), ([1, 2, 3, 4, 5, 6, 7, 8], 4.5), ([5, 100, -99], 2.0)]  # n = 3 cuts nothing
    for values, expected in hand:
        got = float(probe("iqm", *values)[0])
        check(got == expected, f"iqm{values} = {got}, expected {expected}")
    for values in FIXED:
        got = float(probe("iqm", *map(text, values))[0])
        want = trim_mean(values, 0.25)
        check(close(got, want), f"iqm of {values}: C++ {got!r} vs scipy formula {want!r}")
    for i, x in enumerate(FIXED):
        for y in FIXED[max(0, i - 2):i + 1]:
            got = float(probe("improve", ",".join(map(text, x)), ",".join(map(text, y)))[0])
            want = improvement(x, y)
            check(got == want, f"P({x} > {y}): C++ {got!r} vs numpy {want!r}")
    got = float(probe("improve", "1,2,3", "1,2,3")[0])
    check(got == 0.5, f"P(X > X) = {got}, expected 0.5 (ties count half)")
    got = float(probe("improve", "1,1", "0,1,2")[0])
    check(got == 0.5, f"P([1,1] > [0,1,2]) = {got}, expected (2 + 1 + 0) / 6 = 0.5")
    rng = np.random.default_rng(1)
    for n in (1, 2, 5, 50, 2000):
        values = np.sort(np.round(rng.normal(size=n), 3))
        for q in (0.0, 0.025, 0.3, 0.5, 0.975, 1.0):
            got = float(probe("quantile", text(q), *map(text, values))[0])
            want = float(np.quantile(values, q))
            check(got == want, f"quantile n={n} q={q}: C++ {got!r} vs numpy {want!r}")


def check_bootstrap(stream_seed, resamples):
    # Indices bit-for-bit against the Python generator.
    rng = Rng(stream_seed)
    for n in (1, 7, 20):
        rng = Rng(stream_seed)
        lines = probe("indices", n, 200)
        want = [" ".join(str(rng.uniform(n)) for _ in range(n)) for _ in range(200)]
        check(lines == want, f"resample indices for n={n} differ from the reimplemented core/rng.h generator")
    for values in FIXED[2:]:
        estimates, low, high = parse_estimates(probe("boot-iqm", 2000, *map(text, values)))
        want = boot_iqm(stream_seed, values, 2000)
        check(np.allclose(estimates, want, rtol=0, atol=1e-12), f"resampled IQMs of {values} differ")
        lo, hi = np.percentile(want, [2.5, 97.5])
        check(close(low, lo) and close(high, hi), f"IQM interval of {values}: C++ [{low}, {high}] vs numpy [{lo}, {hi}]")
        lo, hi = np.percentile(estimates, [2.5, 97.5])
        check(low == lo and high == hi, f"percentile of the C++ estimates: [{low}, {high}] vs numpy [{lo}, {hi}]")
    pairs = [(FIXED[6], FIXED[7]), (FIXED[8], FIXED[5]), (FIXED[4], FIXED[4])]
    for x, y in pairs:
        estimates, low, high = parse_estimates(probe("boot-improve", 2000, ",".join(map(text, x)), ",".join(map(text, y))))
        want = boot_improve(stream_seed, x, y, 2000)
        check(np.array_equal(estimates, want), f"resampled P(X > Y) for {x} vs {y} differ")
        lo, hi = np.percentile(want, [2.5, 97.5])
        check(close(low, lo) and close(high, hi), f"P interval: C++ [{low}, {high}] vs numpy [{lo}, {hi}]")
    # The sweep's own resample count on a 20-seed cell.
    values = FIXED[8]
    estimates, low, high = parse_estimates(probe("boot-iqm", resamples, *map(text, values)))
    want = boot_iqm(stream_seed, values, resamples)
    check(np.allclose(estimates, want, rtol=0, atol=1e-12), "resampled IQMs at the sweep's resample count differ")


def check_sanity():
    for values in FIXED:
        point = float(probe("iqm", *map(text, values))[0])
        _, low, high = parse_estimates(probe("boot-iqm", 2000, *map(text, values)))
        check(low <= point <= high, f"IQM {point} outside its interval [{low}, {high}] for {values}")
    point = float(probe("iqm", *([0.42] * 9))[0])
    _, low, high = parse_estimates(probe("boot-iqm", 2000, *([0.42] * 9)))
    check(low == point == high and close(point, 0.42), f"constant sample: interval [{low}, {high}], expected zero width at 0.42")
    _, low, high = parse_estimates(probe("boot-improve", 2000, "1,1,1", "1,1"))
    check(low == 0.5 and high == 0.5, f"all ties: P interval [{low}, {high}], expected [0.5, 0.5]")
    pattern = [0.0, 0.0, 0.0, 1.0, 1.0]  # bimodal, like the greedy success of a chaotic learner
    widths = []
    for copies in (2, 8, 32):
        _, low, high = parse_estimates(probe("boot-iqm", 2000, *(pattern * copies)))
        widths.append(high - low)
    check(widths[0] > widths[1] > widths[2], f"IQM interval widths {widths} do not shrink with n = 10, 40, 160")
    widths = []
    for copies in (2, 8, 32):
        x = ",".join(map(text, pattern * copies))
        y = ",".join(map(text, [0.0, 1.0, 0.0, 0.0, 0.0] * copies))
        _, low, high = parse_estimates(probe("boot-improve", 2000, x, y))
        widths.append(high - low)
    check(widths[0] > widths[1] > widths[2], f"P interval widths {widths} do not shrink with n")


def write_run(directory, rng, episodes, goal_share):
    os.makedirs(directory)
    greedy = []
    with open(os.path.join(directory, "metrics.csv"), "w") as f:
        f.write("episode,steps,greedy_return,greedy_length,greedy_reason,greedy_distance,explore_return,wall_seconds\n")
        for episode in range(1, episodes + 1):
            goal = rng.random() < goal_share
            value = round(float(rng.uniform(0.5, 3.5)) if goal else -8.82, 6)
            greedy.append((value, goal))
            f.write(f"{episode},10,{value:.6f},20,{'goal' if goal else 'truncated'},{0 if goal else 7},0.5,0.1\n")
    with open(os.path.join(directory, "summary.json"), "w") as f:
        f.write('{\n  "state_hash": "0x0123456789abcdef",\n  "final_greedy_return": %.6f,\n'
                '  "greedy_success_rate_last50": 0.5,\n  "explore_success_rate_last50": 0.5,\n'
                '  "train_success_rate_last50": 0.5,\n  "first_greedy_success_episode": 3,\n'
                '  "wall_seconds": 1.0\n}\n' % greedy[-1][0])
    # The sweep's per-run scores: the mean of the last 50 returns summed
    # exactly in millionths (the 6 decimals metrics.csv holds), and the goal share.
    last = greedy[-50:]
    return sum(round(v * 1e6) for v, _ in last) / len(last) / 1e6, sum(g for _, g in last) / len(last)


def check_figures(out, table_rows, scores, resamples):
    """`maorl figures` on the sweep folder: the interval plot's numbers are table.csv's, the
    profiles are numpy's."""
    for agent in scores:
        for seed in range(7):
            with open(os.path.join(out, "runs", f"v1-{agent}-seed{seed}", "config.toml"), "w") as f:
                f.write(f'[run]\nenv = "v1"\nagent = "{agent}"\nseed = {seed}\n')
    figures = os.path.join(out, "figs")
    result = subprocess.run([MAORL, "figures", out, "--out", figures, "--format", "svg"], capture_output=True, text=True)
    check(result.returncode == 0, "maorl figures failed: " + result.stdout + result.stderr)
    if result.returncode != 0:
        return
    with open(os.path.join(figures, "interval_iqm_v1.csv")) as f:
        interval_rows = list(csv.DictReader(f))
    check(len(interval_rows) == 4, f"interval_iqm_v1.csv has {len(interval_rows)} rows, expected 4")
    with open(os.path.join(figures, "interval_iqm_v1.svg")) as f:
        svg = f.read()
    for row in interval_rows:
        table = table_rows[row["agent"]]
        name = row["score"]
        for column, table_column in (("iqm", f"iqm_last50_{name}"), ("ci_low", f"iqm_last50_{name}_ci_low"),
                                     ("ci_high", f"iqm_last50_{name}_ci_high")):
            check(row[column] == table[table_column],
                  f"interval plot {row['agent']} {name} {column} = {row[column]}, table.csv {table[table_column]}")
        decimals = 2 if name == "success" else 3
        label = "%.*f [%.*f, %.*f]" % (decimals, float(table[f"iqm_last50_{name}"]), decimals,
                                       float(table[f"iqm_last50_{name}_ci_low"]), decimals,
                                       float(table[f"iqm_last50_{name}_ci_high"]))
        check(label in svg, f"interval_iqm_v1.svg does not print {label!r} for {row['agent']} {name}")
    profile_seed = int(probe("stream-seed", "figures.profile")[0], 16)
    for column, name in ((0, "return"), (1, "success")):
        with open(os.path.join(figures, f"profile_{name}_v1.csv")) as f:
            profile_rows = list(csv.DictReader(f))
        for agent, values in scores.items():
            rows = [[float(r[k]) for k in ("tau", "fraction_above", "band_low", "band_high")]
                    for r in profile_rows if r["agent"] == agent]
            check_profile(profile_seed, values[column], rows, resamples, f"profile_{name}_v1.csv {agent}", 6e-7)


def check_sweep_tables(stream_seed, resamples):
    out = tempfile.mkdtemp(prefix="maorl_stats_e2e_")
    rng = np.random.default_rng(7)
    scores = {}
    for agent, share in (("online", 0.5), ("offline", 0.1)):
        scores[agent] = ([], [])
        for seed in range(7):
            episodes = 30 if seed % 3 == 0 else 73  # shorter runs use all their evaluations
            r, s = write_run(os.path.join(out, "runs", f"v1-{agent}-seed{seed}"), rng, episodes, share * (seed % 4) / 2)
            scores[agent][0].append(r)
            scores[agent][1].append(s)
    result = subprocess.run([MAORL, "sweep", "--envs", "v1", "--agents", "online,offline", "--seeds", "0-6",
                             "--aggregate-only", "--out", out], capture_output=True, text=True)
    check(result.returncode == 0, "maorl sweep --aggregate-only failed: " + result.stderr)
    with open(os.path.join(out, "table.csv")) as f:
        rows = {row["agent"]: row for row in csv.DictReader(f)}
    for agent, (returns, successes) in scores.items():
        row = rows[agent]
        for name, values in (("return", returns), ("success", successes)):
            point = trim_mean(values, 0.25)
            lo, hi = np.percentile(boot_iqm(stream_seed, values, resamples), [2.5, 97.5])
            for column, want in ((f"iqm_last50_{name}", point), (f"iqm_last50_{name}_ci_low", lo),
                                 (f"iqm_last50_{name}_ci_high", hi)):
                got = float(row[column])
                check(abs(got - want) <= 6e-7, f"table.csv {agent} {column} = {got}, numpy {want:.7f}")
    check_figures(out, rows, scores, resamples)
    with open(os.path.join(out, "improvement.csv")) as f:
        improvement_rows = list(csv.DictReader(f))
    check(len(improvement_rows) == 4, f"improvement.csv has {len(improvement_rows)} rows, expected 4")
    for row in improvement_rows:
        column = 1 if row["score"] == "last50_success" else 0
        x = scores[row["agent_x"]][column]
        y = scores[row["agent_y"]][column]
        want = improvement(x, y)
        lo, hi = np.percentile(boot_improve(stream_seed, x, y, resamples), [2.5, 97.5])
        for got, expected, name in ((row["p_improve"], want, "p_improve"), (row["ci_low"], lo, "ci_low"),
                                    (row["ci_high"], hi, "ci_high")):
            check(abs(float(got) - expected) <= 6e-7,
                  f"improvement.csv {row['agent_x']} > {row['agent_y']} ({row['score']}) {name} = {got}, numpy {expected:.7f}")


def main():
    global PROBE, MAORL
    if len(sys.argv) != 3:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    PROBE, MAORL = sys.argv[1], sys.argv[2]
    constants = dict(line.split(" ", 1) for line in probe("constants"))
    stream_seed = int(probe("stream-seed")[0], 16)
    resamples = int(constants["resamples"])
    print(f"numpy {np.__version__}; bootstrap stream '{constants['stream']}' at seed {constants['seed']} "
          f"(stream seed {stream_seed:#018x}), {resamples} resamples")
    check(resamples >= 2000, f"the sweep uses {resamples} bootstrap resamples, fewer than 2000")
    check_point_estimates()
    check_bootstrap(stream_seed, resamples)
    check_sanity()
    check_profiles(stream_seed)
    check_sweep_tables(stream_seed, resamples)
    if FAILURES:
        print(f"{len(FAILURES)} checks failed")
        return 1
    print("all statistics checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
