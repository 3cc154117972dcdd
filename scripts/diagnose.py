#!/usr/bin/env python3
"""Per cell of a sweep (dataset, variant, env, agent): the sampling and HALT
diagnostics of metrics.csv over each run's last 50 episodes, averaged over
the cell's runs (issue 27's diagnosis, docs/results.md).

Columns: runs; greedy and training success (share of the last 50 episodes
that reached the goal); goal mass (probability that a minibatch draw is a
dataset row ending on the goal); HALTs per training episode; OOD rows stored
at the end of the run; rows with nonzero priority at the end.

usage: python3 scripts/diagnose.py SWEEP_DIR [SWEEP_DIR ...]
"""
import collections
import csv
import glob
import os
import statistics
import sys

LAST = 50


def cell_of(path, root):
    # <root>[/<dataset>][/<variant>]/runs/<env>-<agent>-seed<N>/metrics.csv
    parts = os.path.relpath(path, root).split(os.sep)
    run = parts[-2]
    groups = parts[:-3]
    env, agent = run.rsplit("-seed", 1)[0].split("-", 1)
    return (os.path.basename(os.path.normpath(root)), "/".join(groups) or "-", env, agent)


def run_row(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return None
    tail = rows[-LAST:]
    mean = lambda key, f=float: statistics.fmean(f(r[key]) for r in tail)
    return {
        "greedy": statistics.fmean(r["greedy_reason"] == "goal" for r in tail),
        "train": statistics.fmean(r["train_reason"] == "goal" for r in tail),
        "goal_mass": mean("goal_mass"),
        "halts": mean("halts"),
        "ood_rows": float(rows[-1]["ood_rows"]),
        "nonzero": float(rows[-1]["nonzero_priorities"]),
    }


def main():
    if len(sys.argv) < 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    cells = collections.OrderedDict()
    for root in sys.argv[1:]:
        for path in sorted(glob.glob(os.path.join(root, "**", "runs", "*", "metrics.csv"), recursive=True)):
            if not os.path.exists(os.path.join(os.path.dirname(path), "summary.json")):
                continue  # unfinished
            row = run_row(path)
            if row is not None:
                cells.setdefault(cell_of(path, root), []).append(row)
    keys = ["greedy", "train", "goal_mass", "halts", "ood_rows", "nonzero"]
    print("| sweep | dataset/variant | env | agent | runs | " + " | ".join(keys) + " |")
    print("|---" * (5 + len(keys)) + "|")
    for (sweep, group, env, agent), rows in cells.items():
        values = [statistics.fmean(r[k] for r in rows) for k in keys]
        print(f"| {sweep} | {group} | {env} | {agent} | {len(rows)} | " + " | ".join(f"{v:.3g}" for v in values) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
