#!/usr/bin/env python3
"""Per (env, agent) of a sweep folder: the greedy return averaged over the last
50 evaluations of each run, then mean and sample sd over seeds, with the
goal counts and how training episodes ended. A steadier statistic than the
table's final greedy return, which is one evaluation per seed.

usage: python3 scripts/last50.py SWEEP_DIR
"""
import collections
import csv
import os
import statistics
import sys


def main() -> int:
    if len(sys.argv) != 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    runs = os.path.join(sys.argv[1], "runs")
    groups = collections.defaultdict(list)
    for name in sorted(os.listdir(runs)):
        env, agent, seed = name.rsplit("-", 2)
        groups[(env, agent)].append(os.path.join(runs, name, "metrics.csv"))
    print("| env | agent | seeds | greedy return, mean of last 50 evals (mean ± sd over seeds) "
          "| greedy goal evaluations per seed | training goal episodes per seed | training episodes end |")
    print("|---|---|---|---|---|---|---|")
    for (env, agent), paths in groups.items():
        means, greedy_goals, train_goals = [], [], []
        ends = collections.Counter()
        for path in paths:
            with open(path, newline="") as f:
                rows = list(csv.DictReader(f))
            means.append(statistics.mean(float(r["greedy_return"]) for r in rows[-50:]))
            greedy_goals.append(sum(r["greedy_reason"] == "goal" for r in rows))
            train_goals.append(sum(r["train_reason"] == "goal" for r in rows))
            ends.update(r["train_reason"] for r in rows)
        sd = statistics.stdev(means) if len(means) > 1 else 0.0
        end_text = ", ".join(f"{k} {v}" for k, v in sorted(ends.items()))
        print(f"| {env} | {agent} | {len(paths)} | {statistics.mean(means):.3f} ± {sd:.3f} "
              f"| {', '.join(map(str, greedy_goals))} | {', '.join(map(str, train_goals))} | {end_text} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
