#!/usr/bin/env python3
"""The engine's three hot kernels beside PyTorch versions of the same work,
timed in one invocation on the same machine (docs/performance.md, "PyTorch
peers"):

    .venv/bin/python scripts/bench_peers.py [--build build] [--repetitions 5]

- DQN step: one Double-DQN gradient step of the 3-32-3 ReLU network on a
  batch of 32 (online argmax at s', target value, squared TD error, backward,
  gradient clipped at norm 1, Adam). Ours: bench_models_dqn BM_DqnTrainStep.
- Dense align iteration: one align step of the dense reference at the
  benchmark's M (b = K_XY^T w over the 10,000-slot ring, then the default
  3 iterations of K_YY p, gradient, the fixed step of pgd and the projection
  onto the simplex {p >= 0, sum p = C}). Ours: bench_align_step BM_DensePushAndStep/9 (the dense float
  reference) and BM_SparsePushAndStep/9 (the engine's sparse step), each with
  the push of one rollout row, which the PyTorch side leaves out.
- SNGP epoch: one epoch over the v0 one-step rows of the dynamics model
  (input 4, fixed input layer, H = 128 with one spectrally normalised
  residual layer and one power iteration per step, 1,024 fixed cosine
  features, beta 3 x 1024 trained by Adam on the MSE plus 0.5 mean beta^2,
  batches of 64). Ours: bench_models_sngp BM_SngpTrainEpochV0/128.

Each PyTorch figure is the median over repetitions of the mean time per call
of a timed loop after a warm-up, on one thread (torch.set_num_threads(1), as
the engine's kernels are single-threaded); the engine's are Google
Benchmark's medians over the same number of repetitions. The inputs of the
PyTorch side are random data of the engine benchmarks' shapes: the timings do
not depend on the values.
"""
import argparse
import json
import math
import statistics
import subprocess
import sys
import time

import torch


def engine_median(binary, name, repetitions):
    """Google Benchmark's median real time (microseconds) and counters of one benchmark."""
    out = subprocess.run([binary, f"--benchmark_filter=^{name}$", f"--benchmark_repetitions={repetitions}",
                          "--benchmark_report_aggregates_only=true", "--benchmark_format=json",
                          "--benchmark_time_unit=us"], capture_output=True, text=True, check=True).stdout
    for b in json.loads(out)["benchmarks"]:
        if b.get("aggregate_name") == "median":
            scale = {"ns": 1e-3, "us": 1.0, "ms": 1e3, "s": 1e6}[b["time_unit"]]
            return b["real_time"] * scale, b
    sys.exit(f"bench_peers: error: {binary} printed no median for {name}")


def torch_median(step, calls, repetitions, warmup=None):
    for _ in range(warmup if warmup is not None else max(1, calls // 10)):
        step()
    means = []
    for _ in range(repetitions):
        t0 = time.perf_counter()
        for _ in range(calls):
            step()
        means.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(means)


def mlp(hidden):
    return torch.nn.Sequential(torch.nn.Linear(3, hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, 3))


def dqn_step_fn():
    torch.manual_seed(0)
    online, target = mlp(32), mlp(32)
    target.load_state_dict(online.state_dict())
    adam = torch.optim.Adam(online.parameters(), lr=1e-3)
    s = torch.randint(-9, 10, (32, 3)).float()
    s2 = torch.randint(-9, 10, (32, 3)).float()
    a = torch.randint(0, 3, (32, 1))
    r = torch.rand(32) - 0.5
    done = (torch.rand(32) < 0.1).float()
    discount = torch.full((32,), 0.98 ** 2)

    def step():
        with torch.no_grad():
            best = online(s2).argmax(dim=1, keepdim=True)
            y = r + discount * (1.0 - done) * target(s2).gather(1, best).squeeze(1)
        q = online(s).gather(1, a).squeeze(1)
        loss = torch.nn.functional.mse_loss(q, y)
        adam.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(online.parameters(), 1.0)
        adam.step()
    return step


def project_capped_simplex(p, total):
    """Euclidean projection onto {p >= 0, sum p = total} (the sort-based rule)."""
    u, _ = torch.sort(p, descending=True)
    css = torch.cumsum(u, 0) - total
    k = torch.arange(1, p.numel() + 1, dtype=p.dtype)
    rho = torch.nonzero(u - css / k > 0).max()
    theta = css[rho] / (rho + 1)
    return torch.clamp(p - theta, min=0.0)


def dense_align_fn(m, ring, iterations):
    torch.manual_seed(0)
    kyy = torch.rand(m, m)
    kyy = 0.5 * (kyy + kyy.T)
    kxy = torch.rand(ring, m)
    w = torch.ones(ring)
    total = float(m)
    # pgd's fixed step 1 / (2 G), G the largest absolute row sum of K_YY (aligner_fixed_step).
    step_size = 1.0 / (2.0 * max(1.0, float(kyy.abs().sum(dim=1).max())))
    p = torch.full((m,), total / m, dtype=torch.float64)

    def step():
        nonlocal p
        b = (kxy.T @ w).double()
        for _ in range(iterations):
            g = 2.0 * ((kyy @ p.float()).double() - b)
            p = project_capped_simplex(p - step_size * g, total)
    return step


class Sngp(torch.nn.Module):
    def __init__(self, hidden=128, features=1024):
        super().__init__()
        self.inp = torch.nn.Linear(4, hidden)
        self.inp.requires_grad_(False)  # train_input_layer = false: a fixed isometry times c
        self.res = torch.nn.utils.parametrizations.spectral_norm(torch.nn.Linear(hidden, hidden), n_power_iterations=1)
        self.register_buffer("w_rff", torch.randn(features, hidden))
        self.register_buffer("b_rff", torch.rand(features) * 2 * math.pi)
        self.beta = torch.nn.Linear(features, 3, bias=False)

    def forward(self, x):
        h = self.inp(1.5 * x)
        h = h + torch.relu(self.res(h))
        return self.beta(torch.cos(h @ self.w_rff.T + self.b_rff))


def sngp_epoch_fn(rows):
    torch.manual_seed(0)
    model = Sngp()
    adam = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-3)
    x = torch.randn(rows, 4)
    y = torch.randn(rows, 3)

    def epoch():
        order = torch.randperm(rows)
        for start in range(0, rows, 64):
            idx = order[start:start + 64]
            loss = torch.nn.functional.mse_loss(model(x[idx]), y[idx]) + 0.5 * model.beta.weight.pow(2).mean()
            adam.zero_grad(set_to_none=True)
            loss.backward()
            adam.step()
    return epoch


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--build", default="build")
    ap.add_argument("--repetitions", type=int, default=5)
    a = ap.parse_args()
    torch.set_num_threads(1)
    reps = a.repetitions
    bench = f"{a.build}/tests"
    rows = []
    ours, _ = engine_median(f"{bench}/bench_models_dqn", "BM_DqnTrainStep", reps)
    rows.append(("DQN step (3-32-3, batch 32)", ours, None, torch_median(dqn_step_fn(), 2000, reps)))
    dense, info = engine_median(f"{bench}/bench_align_step", "BM_DensePushAndStep/9/iterations:10", reps)
    sparse, _ = engine_median(f"{bench}/bench_align_step", "BM_SparsePushAndStep/9", reps)
    m = int(info["M"])
    rows.append((f"align step (M = {m}, ring 10,000, 3 pgd iterations)", sparse, dense,
                 torch_median(dense_align_fn(m, 10000, 3), 10, reps, warmup=2)))
    epoch, info = engine_median(f"{bench}/bench_models_sngp", "BM_SngpTrainEpochV0/128", reps)
    n = int(info["rows"])
    rows.append((f"SNGP epoch (v0, {n} rows, H 128, D 1024)", epoch, None, torch_median(sngp_epoch_fn(n), 2, reps, warmup=1)))
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread; medians of {reps} repetitions, microseconds")
    print("| kernel | engine | engine's dense reference | PyTorch | PyTorch / engine |")
    print("|---|---|---|---|---|")
    for name, engine, reference, peer in rows:
        ref = f"{reference:,.1f}" if reference is not None else "-"
        print(f"| {name} | {engine:,.1f} | {ref} | {peer:,.1f} | {peer / engine:,.1f}x |")


if __name__ == "__main__":
    main()
