#!/usr/bin/env python3
"""Sampling mass on the goal against greedy success, run by run (docs/results.md "Open readings").

Usage: python3 scripts/goal_mass.py SWEEP_DIR [SWEEP_DIR ...]

Reads every finished gradalign run's metrics.csv under the sweep folders
(OUT/runs/... and, for --variants sweeps, OUT/<variant>/runs/...). For each
run: the mean goal_mass (probability that a minibatch draw is a dataset row
ending on the goal) and the greedy success over the last 50 episodes. Prints
the Spearman rank correlation between the two and the mean success by goal-mass
band. Runs shorter than their configured episodes (unfinished) are skipped.
"""
import csv
import glob
import statistics
import sys


def ranks(values):
    order = sorted(range(len(values)), key=lambda i: values[i])
    out = [0.0] * len(values)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and values[order[j + 1]] == values[order[i]]:
            j += 1
        for k in range(i, j + 1):
            out[order[k]] = (i + j) / 2  # ties share the mean rank
        i = j + 1
    return out


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    points = []
    for root in sys.argv[1:]:
        for path in sorted(glob.glob(f"{root}/runs/*-gradalign-seed*/metrics.csv") +
                           glob.glob(f"{root}/*/runs/*-gradalign-seed*/metrics.csv")):
            if ".partial" in path:
                continue
            summary = path.replace("metrics.csv", "summary.json")
            if not glob.glob(summary):
                continue
            rows = list(csv.DictReader(open(path)))[-50:]
            if len(rows) < 50:
                continue
            mass = statistics.mean(float(r["goal_mass"]) for r in rows)
            success = sum(r["greedy_reason"] == "goal" for r in rows) / len(rows)
            points.append((mass, success, path))
    if len(points) < 3:
        sys.exit("fewer than 3 finished gradalign runs")
    a = ranks([p[0] for p in points])
    b = ranks([p[1] for p in points])
    ma, mb = statistics.mean(a), statistics.mean(b)
    rho = sum((x - ma) * (y - mb) for x, y in zip(a, b)) / (sum((x - ma) ** 2 for x in a) * sum((y - mb) ** 2 for y in b)) ** 0.5
    print(f"runs={len(points)} spearman={rho:.3f}")
    for low, high in ((0.0, 0.003), (0.003, 0.01), (0.01, 1.0)):
        band = [p for p in points if low <= p[0] < high]
        if band:
            print(f"goal_mass in [{low}, {high}): runs={len(band)} mean_success={statistics.mean(p[1] for p in band):.3f} "
                  f"runs_with_success_above_0.05={sum(p[1] > 0.05 for p in band)}")


if __name__ == "__main__":
    main()
