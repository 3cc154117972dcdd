#!/usr/bin/env python3
"""Writes a synthetic sweep folder (summary.json and a metrics.csv with the
real header per run) for timing `maorl sweep --aggregate-only`; no run is
started. Greedy outcomes are bimodal per seed, as in the real sweeps.

usage: python3 scripts/fake_sweep.py OUT [--seeds 20] [--episodes 300]
then:  maorl sweep --envs v0,v1 --agents offline,gradalign,online,nsa,mborl --seeds 0-19 --aggregate-only --out OUT
"""
import argparse
import os
import random

HEADER = ("episode,steps,global_step,train_return,train_reason,greedy_return,greedy_length,greedy_reason,"
          "greedy_distance,explore_return,explore_reason,explore_distance,epsilon,mean_loss,mmd,nonzero_priorities,"
          "max_priority,goal_mass,ood_rows,halts,state_hash,wall_seconds\n")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("out")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--episodes", type=int, default=300)
    args = parser.parse_args()
    rng = random.Random(0)
    for env in ("v0", "v1"):
        for agent in ("offline", "gradalign", "online", "nsa", "mborl"):
            for seed in range(args.seeds):
                directory = os.path.join(args.out, "runs", f"{env}-{agent}-seed{seed}")
                os.makedirs(directory, exist_ok=True)
                share = rng.choice([0.0, 0.0, 0.1, 0.6, 0.9])
                rows = []
                for episode in range(1, args.episodes + 1):
                    goal = rng.random() < share
                    greedy = round(rng.uniform(2.0, 3.5), 6) if goal else -8.82
                    rows.append(f"{episode},1764,{episode * 1764},-1.5,truncated,{greedy:.6f},30,"
                                f"{'goal' if goal else 'truncated'},{0 if goal else 9},-1.0,truncated,5,0.1,0.01,0,0,0,0,0,0,"
                                f"0x0123456789abcdef,{episode * 0.01:.3f}\n")
                with open(os.path.join(directory, "metrics.csv"), "w") as f:
                    f.write(HEADER + "".join(rows))
                with open(os.path.join(directory, "summary.json"), "w") as f:
                    f.write('{\n  "state_hash": "0x0123456789abcdef",\n  "final_greedy_return": -8.820000,\n'
                            f'  "greedy_success_rate_last50": {share:.4f},\n  "explore_success_rate_last50": 0.5,\n'
                            '  "train_success_rate_last50": 0.5,\n  "first_greedy_success_episode": -1,\n'
                            '  "wall_seconds": 3.0\n}\n')
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
