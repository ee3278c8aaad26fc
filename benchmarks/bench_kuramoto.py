"""Batched Kuramoto simulator vs a straightforward per-simulation Python loop.

    python benchmarks/bench_kuramoto.py            # B = 1000, n = 6, 10 000 steps

Both run in this process: the baseline loops over simulations and steps, one numpy step per
simulation (B = 1) - what one writes without batching. It is timed on a subset of simulations and
steps; both figures are normalized to oscillator-steps per second.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from chronos_py.core import graphs, kuramoto


def batched(B: int, n: int, steps: int, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    K = kuramoto.coupling_matrix(graphs.ring(n), 1.25, "group_size")
    theta = rng.uniform(-np.pi, np.pi, (B, n))
    f = kuramoto.GaussianFrequencies(rng.uniform(3.4, 4.6, (B, n)), 0.3, rng)
    t0 = time.perf_counter()
    for k in range(steps):
        theta = kuramoto.euler_step(theta, f(k), K, 0.01)
    dt = time.perf_counter() - t0
    return B * n * steps / dt


def per_simulation_loop(B: int, n: int, steps: int, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    K = kuramoto.coupling_matrix(graphs.ring(n), 1.25, "group_size")
    t0 = time.perf_counter()
    for b in range(B):
        theta = rng.uniform(-np.pi, np.pi, (1, n))
        mean = rng.uniform(3.4, 4.6, (1, n))
        for k in range(steps):
            omega = mean + 0.3 * rng.standard_normal((1, n))
            theta = kuramoto.euler_step(theta, omega, K, 0.01)
    dt = time.perf_counter() - t0
    return B * n * steps / dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--n", type=int, default=6)
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--baseline-sims", type=int, default=20)
    ap.add_argument("--baseline-steps", type=int, default=2000)
    args = ap.parse_args()
    fast = batched(args.batch, args.n, args.steps)
    slow = per_simulation_loop(args.baseline_sims, args.n, args.baseline_steps)
    out = {
        "batched_osc_steps_per_s": fast,
        "loop_osc_steps_per_s": slow,
        "ratio": fast / slow,
        "config": vars(args),
        "machine": f"{platform.machine()} {platform.processor() or ''} python {platform.python_version()} numpy {np.__version__}",
    }
    print(f"batched: {fast:,.0f} oscillator-steps/s (B={args.batch}, n={args.n}, {args.steps} steps)")
    print(f"loop:    {slow:,.0f} oscillator-steps/s ({args.baseline_sims} sims x {args.baseline_steps} steps)")
    print(f"ratio:   {fast / slow:.1f}x  (target >= 50x)")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
