#!/usr/bin/env python3
"""The open-readings table of docs/results.md from a `maorl sweep --variants` folder.

Usage: python3 scripts/ablation_table.py OUT [--baseline-variant default]

Reads OUT/table.csv and OUT/improvement.csv (written by maorl sweep; run
`maorl sweep ... --aggregate-only` first to refresh them) and prints one
Markdown row per (variant, env) of gradalign: IQM [95% CI] of the last-50
greedy return and greedy success, the mean epsilon-0.05 and training
success, P(gradalign > naive offline) on last-50 greedy success with its
interval, seeds and mean wall seconds per run.
"""
import csv
import sys


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    out = sys.argv[1]
    baseline = sys.argv[3] if len(sys.argv) > 3 and sys.argv[2] == "--baseline-variant" else "default"
    rows = list(csv.DictReader(open(f"{out}/table.csv")))
    improvement = list(csv.DictReader(open(f"{out}/improvement.csv")))
    p = {}
    for r in improvement:
        if r["score"] == "last50_success" and r["agent_x"] == "gradalign" and r["agent_y"] == "offline" \
                and r["variant_y"] == baseline and r["p_improve"] != "":
            p[(r["variant_x"], r["env"])] = (float(r["p_improve"]), float(r["ci_low"]), float(r["ci_high"]))
    print("| reading (variant) | env | seeds | last-50 greedy return, IQM [95% CI] | greedy success, IQM [95% CI] "
          "| eps-0.05 success (mean) | training success (mean) | P(> offline), greedy success [95% CI] | wall s per run |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r["agent"] != "gradalign" or r["iqm_last50_return"] == "":
            continue
        f = lambda k, d=3: f"{float(r[k]):.{d}f}"
        key = (r["variant"], r["env"])
        pi = f"{p[key][0]:.2f} [{p[key][1]:.2f}, {p[key][2]:.2f}]" if key in p else "–"
        print(f"| {r['variant']} | {r['env']} | {r['seeds']} | {f('iqm_last50_return')} [{f('iqm_last50_return_ci_low')}, "
              f"{f('iqm_last50_return_ci_high')}] | {f('iqm_last50_success', 2)} [{f('iqm_last50_success_ci_low', 2)}, "
              f"{f('iqm_last50_success_ci_high', 2)}] | {f('explore_success_rate', 2)} | {f('train_success_rate', 2)} | {pi} "
              f"| {f('wall_seconds_mean', 0)} |")


if __name__ == "__main__":
    main()
