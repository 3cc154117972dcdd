"""Cost of one GridWorld step from Python (docs/performance.md, "From Python").

    PYTHONPATH=build/python /usr/bin/python3 tests/python/bench_step.py

Times, with timeit, 7 repeats of 100000 calls each (medians, microseconds per call):
  maorl.GridWorld.step      the engine's step through the extension
  python table env .step    a pure-Python env over a numpy transition table with the same
                            return values (new float32 obs, reward, flags, info dict)
  numpy table lookup only   just the table indexing of that env (a lower bound for Python)
The actions cycle through 0, 1, 2 from a pose where no episode ends (max_steps is raised).
"""
import statistics
import timeit

import numpy as np

import maorl

CALLS = 100_000
REPEATS = 7


def per_call_us(statement, setup_each, namespace):
    times = []
    for _ in range(REPEATS):
        setup_each()
        times.append(timeit.timeit(statement, globals=namespace, number=CALLS) / CALLS * 1e6)
    return statistics.median(times), min(times), max(times)


class TableEnv:
    """GridWorld as a numpy transition table, stepped in pure Python."""

    def __init__(self, layout="v0"):
        env = maorl.GridWorld(layout, max_steps=10**6)
        self.next = np.zeros((21, 21, 4, 3, 3), np.int32)
        self.reward = np.zeros((21, 21, 4, 3), np.float32)
        self.done = np.zeros((21, 21, 4, 3), np.bool_)
        for y in range(21):
            for x in range(21):
                if env.cells[y, x] != 0:
                    continue
                for d in range(4):
                    for a in range(3):
                        env.reset(options={"pose": (x, y, d)})
                        _, r, term, _, info = env.step(a)
                        self.next[x, y, d, a] = info["pose"]
                        self.reward[x, y, d, a] = r
                        self.done[x, y, d, a] = term
        self.pose = (7, 2, 0)

    def step(self, action):
        x, y, d = self.pose
        nx, ny, nd = self.next[x, y, d, action].tolist()
        self.pose = (nx, ny, nd)
        obs = np.array((nx - 10, ny - 10, nd - 1), dtype=np.float32)
        term = bool(self.done[x, y, d, action])
        return obs, float(self.reward[x, y, d, action]), term, False, {"pose": self.pose, "reason": "none"}


def main():
    env = maorl.GridWorld("v0", max_steps=10**6)
    table = TableEnv("v0")
    ns = {"env": env, "table": table, "next": table.next, "i": 0}

    def reset_env():
        env.reset(seed=0, options={"pose": (7, 2, 0)})

    def reset_table():
        table.pose = (7, 2, 0)

    rows = [
        ("maorl.GridWorld.step", per_call_us("env.step(0)", reset_env, ns)),
        ("python table env .step", per_call_us("table.step(0)", reset_table, ns)),
        ("numpy table lookup only", per_call_us("next[7, 2, 0, 0]", reset_table, ns)),
    ]
    print("%-26s %10s %10s %10s" % ("", "median us", "min us", "max us"))
    for name, (median, low, high) in rows:
        print("%-26s %10.3f %10.3f %10.3f" % (name, median, low, high))


if __name__ == "__main__":
    main()
