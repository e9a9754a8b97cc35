"""Benchmarks of the Python package (not tests): prints two tables.

1. Step times on the underbody cell: the Rust core alone, `CellEnv.step` from Python
   (a random allowed action each step, as an agent would pick it), and the
   vectorized environment (one Rust call steps 256 environments).
2. A verification of 10^7 paths (one `R=? [F cycle_completed]` property of
   small_glue) in this process, and with `cellc.distributed.verify` on 1, 2 and 4
   Ray workers of one thread each (on a 2-core machine, 4 workers are simulated:
   they share the cores).

    python python/bench/bench.py [--paths N] [--skip-ray]
"""

import argparse
import math
import os
import pathlib
import re
import time

import numpy as np

import cellc

ROOT = pathlib.Path(__file__).resolve().parents[2]


def step_times():
    cell = cellc.compile(ROOT / "examples" / "underbody.cell")
    env = cell.env(evaluations=False, monitor=False)
    rust = env.rust_step_seconds(1_000_000)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n = 200_000
    picks = rng.random(n)
    t0 = time.perf_counter()
    for i in range(n):
        allowed = np.flatnonzero(env.action_masks())
        _, _, term, trunc, _ = env.step(allowed[int(picks[i] * len(allowed))])
        if term or trunc:
            env.reset()
    py = (time.perf_counter() - t0) / n
    k = 256
    venv = cell.vector_env(k)
    venv.reset(seed=0)
    steps = 2000
    t0 = time.perf_counter()
    for _ in range(steps):
        m = venv.action_masks()
        venv.step((m.cumsum(1) == 1).argmax(1))
    vec = (time.perf_counter() - t0) / (steps * k)
    print("| step (underbody) | µs per step |")
    print("|---|---:|")
    print(f"| Rust core | {rust * 1e6:.3f} |")
    print(f"| Python `CellEnv.step` (random masked action) | {py * 1e6:.3f} |")
    print(f"| vectorized, {k} envs per call (per env-step) | {vec * 1e6:.3f} |")


def verification(paths, skip_ray):
    text = (ROOT / "examples" / "small_glue.cell").read_text()
    text = re.sub(r"\n\s*property [^\n]*", "", text)
    text = text.rstrip().rstrip("}") + "  property cycle = R =? [ F cycle_completed ];\n}\n"
    cell = cellc.compile(text=text)
    width = math.sqrt(math.log(2 / (1 - 0.99)) / (2 * paths))
    rows = []
    t0 = time.perf_counter()
    whole = cell.verify(width=width, seed=1)
    rows.append(("this process (all cores)", time.perf_counter() - t0))
    n = whole["properties"][0]["iterations"]
    if not skip_ray:
        import ray

        import cellc.distributed as dist

        for workers in (1, 2, 4):
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                log_to_driver=False,
                runtime_env={"env_vars": {"RAYON_NUM_THREADS": "1"}},
            )
            t0 = time.perf_counter()
            d = dist.verify(cell, shards=workers * 4, width=width, seed=1)
            rows.append((f"Ray, {workers} worker(s) of 1 thread", time.perf_counter() - t0))
            a = {k: v for k, v in d["properties"][0].items() if k != "seconds"}
            b = {k: v for k, v in whole["properties"][0].items() if k != "seconds"}
            assert a == b, (a, b)
            ray.shutdown()
    print(f"\n| verification of {n} paths ({os.cpu_count()} cores) | seconds |")
    print("|---|---:|")
    for name, s in rows:
        print(f"| {name} | {s:.2f} |")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--paths", type=int, default=10_000_000)
    ap.add_argument("--skip-ray", action="store_true")
    a = ap.parse_args()
    step_times()
    verification(a.paths, a.skip_ray)
