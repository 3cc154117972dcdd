#!/usr/bin/env python3
"""Trains d3rlpy 2.8.1's DiscreteCQL or DoubleDQN offline on a dataset of the
suite, beside the engine's cql or offline runs of the same seeds, and prints
both side by side (docs/results.md, "d3rlpy trained beside ours").

    .venv/bin/python scripts/d3rlpy_compare.py --suite DATASETS --runs RUNS \
        --algo cql|ddqn --env v0 --dataset expert|medium|exhaustive --seeds 0-9 [--episodes N] --out CSV

DATASETS is a `maorl dataset suite` folder (read with minari.load_dataset, the
path a researcher takes); RUNS is the `runs` folder of the engine's sweep of the same cell
(`maorl sweep --agents cql|offline --datasets NAME`: SWEEP/NAME/runs), whose metrics.csv gives,
per seed, the number of gradient steps at which each of its 300 greedy
evaluations happened (one gradient step per pacing step, docs/decisions.md
D15, D61). d3rlpy is evaluated after the same numbers of gradient steps, so
the two sides differ only in the implementation, the minibatch stream and the
start directions of the evaluations.

The d3rlpy side takes the engine's hyperparameters (docs/baselines.md): a
3-32-3 ReLU MLP, Adam at 1e-3 (eps 1e-8) with the gradient clipped at norm 1,
minibatches of 32, a hard target copy every 1,000 steps, gamma 0.98 over
2-step targets, CQL's alpha 1. What stays d3rlpy's: its Huber TD loss (the
engine's is squared), its weight initialisation and its sampler (uniform over
transitions, with replacement within a minibatch). The behaviour files' n-step
windows are d3rlpy's MultiStepTransitionPicker(2, 0.98); the exhaustive file's
rows are 2-step already (one single-step episode per row, docs/dataset_format.md),
so they are given as they are with the bootstrap discounted by 0.98^2.

The greedy evaluation is the engine's (docs/decisions.md D12): from the start
cell with a start direction drawn by the native maorl.GridWorld (seeded with
the run seed plus 10,000, a stream of its own), argmax of the Q-values with the
lowest action on ties, in the true GridWorld up to its step limit; the score of
a run is the share of its last 50 evaluations that reach the goal. IQM and
intervals are rliable's (stratified bootstrap, 2,000 resamples), for both sides.
"""
import argparse
import csv
import glob
import os
import sys
import time
import warnings

import numpy as np

warnings.filterwarnings("ignore", message="Gym has been unmaintained")
import d3rlpy  # noqa: E402
import minari  # noqa: E402
import torch  # noqa: E402
from rliable import library as rly  # noqa: E402
from rliable import metrics  # noqa: E402

import maorl  # noqa: E402

GAMMA = 0.98
N_STEP = 2
HIDDEN = 32
LAST = 50


def parse_seeds(text):
    seeds = []
    for part in text.split(","):
        if "-" in part:
            lo, hi = part.split("-")
            seeds.extend(range(int(lo), int(hi) + 1))
        else:
            seeds.append(int(part))
    return seeds


def d3rlpy_dataset(dataset_id, exhaustive):
    """The Minari dataset as a d3rlpy MDPDataset whose transitions are the engine's rows.

    A terminated episode ends on its last step (d3rlpy's terminal: no
    bootstrap). A truncated one gets its final observation appended as an
    extra step with a timeout, so that its last real step keeps its next
    observation (d3rlpy drops the last step of a timed-out episode).
    """
    data = minari.load_dataset(dataset_id)
    obs, act, rew, term, tout = [], [], [], [], []
    for ep in data.iterate_episodes():
        t = len(ep.actions)
        terminated = bool(ep.terminations[-1])
        if terminated:
            obs.append(ep.observations[:t])
            act.append(ep.actions)
            rew.append(ep.rewards)
            term.append(np.eye(1, t, t - 1)[0])
            tout.append(np.zeros(t))
        else:
            obs.append(ep.observations[:t + 1])
            act.append(np.concatenate([ep.actions, [0]]))
            rew.append(np.concatenate([ep.rewards, [0.0]]))
            term.append(np.zeros(t + 1))
            tout.append(np.eye(1, t + 1, t)[0])
    picker = d3rlpy.dataset.BasicTransitionPicker() if exhaustive else d3rlpy.dataset.MultiStepTransitionPicker(N_STEP, GAMMA)
    return d3rlpy.dataset.MDPDataset(
        observations=np.concatenate(obs).astype(np.float32),
        actions=np.concatenate(act).astype(np.int64),
        rewards=np.concatenate(rew).astype(np.float32),
        terminals=np.concatenate(term).astype(np.float32),
        timeouts=np.concatenate(tout).astype(np.float32),
        transition_picker=picker,
        action_space=d3rlpy.ActionSpace.DISCRETE,
        action_size=3,
    )


class Transitions:
    """Every transition of the dataset, picked once by d3rlpy's own transition picker.

    Minibatches are then drawn as d3rlpy's ReplayBuffer draws them (uniform
    over transitions, with replacement, from numpy's global generator that
    d3rlpy.seed seeds), without its per-transition Python loop, which costs
    half of a d3rlpy step here.
    """

    def __init__(self, dataset):
        picked = [dataset.sample_transition_batch.__self__._transition_picker(*dataset._buffer[i])
                  for i in range(dataset.transition_count)]
        whole = d3rlpy.dataset.TransitionMiniBatch.from_transitions(picked)
        self.arrays = {f: getattr(whole, f) for f in ("observations", "actions", "rewards", "next_observations",
                                                      "next_actions", "terminals", "intervals")}
        self.count = dataset.transition_count

    def sample(self, batch_size):
        index = np.random.randint(self.count, size=batch_size)
        return d3rlpy.dataset.TransitionMiniBatch(transitions=[], **{f: a[index] for f, a in self.arrays.items()})


def algorithm(name, gamma):
    common = dict(
        batch_size=32,
        gamma=gamma,
        learning_rate=1e-3,
        optim_factory=d3rlpy.optimizers.AdamFactory(eps=1e-8, clip_grad_norm=1.0),
        encoder_factory=d3rlpy.models.encoders.VectorEncoderFactory(hidden_units=[HIDDEN], activation="relu"),
        target_update_interval=1000,
    )
    if name == "cql":
        return d3rlpy.algos.DiscreteCQLConfig(alpha=1.0, **common).create(device="cpu:0")
    return d3rlpy.algos.DoubleDQNConfig(**common).create(device="cpu:0")


class Evaluator:
    """Greedy rollouts in the native GridWorld from a table of the policy's action at every pose."""

    def __init__(self, layout, seed):
        self.env = maorl.GridWorld(layout)
        self.env.reset(seed=seed + 10000)
        w = h = 21
        poses = np.array([(x, y, d) for y in range(h) for x in range(w) for d in range(4)], np.float32)
        self.obs = poses - np.array([10, 10, 1], np.float32)

    def greedy_reaches_goal(self, algo):
        actions = algo.predict(self.obs)
        _, info = self.env.reset()
        while True:
            x, y, d = info["pose"]
            _, _, terminated, truncated, info = self.env.step(int(actions[(y * 21 + x) * 4 + d]))
            if terminated or truncated:
                return info["reason"] == "goal"


def engine_schedule(run_dir, episodes):
    """From the run's metrics.csv: the gradient steps at each of its first `episodes` evaluations,
    the share of the last 50 of those that reached the goal, and the same share over the whole run's last 50."""
    with open(os.path.join(run_dir, "metrics.csv")) as f:
        rows = list(csv.DictReader(f))
    if len(rows) < episodes:
        sys.exit(f"d3rlpy_compare: error: {run_dir} has {len(rows)} episodes, fewer than --episodes {episodes}")
    steps = np.array([int(r["global_step"]) for r in rows[:episodes]])
    goals = [r["greedy_reason"] == "goal" for r in rows]
    return steps, float(np.mean(goals[episodes - LAST:episodes])), float(np.mean(goals[-LAST:]))


def iqm_ci(scores):
    scores = np.asarray(scores, np.float64).reshape(-1, 1)
    point, ci = rly.get_interval_estimates({"x": scores}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=2000)
    return point["x"][0], ci["x"][:, 0]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--suite", required=True)
    ap.add_argument("--runs", required=True)
    ap.add_argument("--algo", choices=["cql", "ddqn"], required=True)
    ap.add_argument("--env", default="v0")
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--episodes", type=int, default=300,
                    help="score both sides on the last 50 of the engine's first N evaluations (50..300)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    if not LAST <= a.episodes <= 300:
        sys.exit(f"d3rlpy_compare: error: --episodes {a.episodes} is outside 50..300")
    os.environ["MINARI_DATASETS_PATH"] = os.path.abspath(a.suite)
    torch.set_num_threads(1)
    exhaustive = a.dataset == "exhaustive"
    dataset = d3rlpy_dataset(f"gridworld-{a.env}/{a.dataset}-v0", exhaustive)
    transitions = Transitions(dataset)
    done = {}
    if os.path.exists(a.out):
        with open(a.out) as f:
            done = {int(r["seed"]): r for r in csv.DictReader(f)}
    for seed in parse_seeds(a.seeds):
        if seed in done:
            continue
        matches = glob.glob(os.path.join(a.runs, f"{a.env}-*-seed{seed}"))
        if len(matches) != 1:
            sys.exit(f"d3rlpy_compare: error: want one run of {a.env}/{a.dataset} seed {seed} in {a.runs}, found {len(matches)}")
        steps, ours, ours_whole = engine_schedule(matches[0], a.episodes)
        d3rlpy.seed(seed)
        algo = algorithm(a.algo, GAMMA ** N_STEP if exhaustive else GAMMA)
        algo.build_with_dataset(dataset)
        evaluator = Evaluator(a.env, seed)
        goals = []
        first_scored = len(steps) - LAST
        t0 = time.time()
        done_steps = 0
        for i, target in enumerate(steps):
            while done_steps < target:
                algo.update(transitions.sample(32))
                done_steps += 1
            if i >= first_scored:
                goals.append(evaluator.greedy_reaches_goal(algo))
        row = dict(seed=seed, episodes=a.episodes, gradient_steps=int(steps[-1]), d3rlpy=float(np.mean(goals)),
                   engine=ours, engine_300=ours_whole, seconds=round(time.time() - t0, 1))
        print(row, flush=True)
        new = not os.path.exists(a.out)
        with open(a.out, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(row))
            if new:
                w.writeheader()
            w.writerow(row)
        done[seed] = {k: str(v) for k, v in row.items()}
    rows = [done[s] for s in parse_seeds(a.seeds)]
    np.random.seed(0)  # the bootstrap's resamples, so the printed intervals are reproducible
    for side in ("engine", "d3rlpy", "engine_300"):
        point, (lo, hi) = iqm_ci([float(r[side]) for r in rows])
        print(f"{a.env} {a.dataset} {a.algo} {side}: IQM {point:.2f} [{lo:.2f}, {hi:.2f}] over {len(rows)} seeds")
    pairs = {"engine,d3rlpy": (np.array([[float(r["engine"])] for r in rows]), np.array([[float(r["d3rlpy"])] for r in rows]))}
    point, ci = rly.get_interval_estimates(pairs, metrics.probability_of_improvement, reps=2000)
    p, (lo, hi) = point["engine,d3rlpy"], ci["engine,d3rlpy"]
    print(f"{a.env} {a.dataset} {a.algo}: P(engine > d3rlpy) {float(p):.2f} [{float(lo):.2f}, {float(hi):.2f}]")


if __name__ == "__main__":
    main()
