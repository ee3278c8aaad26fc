"""Cost per avatar step of the model-predictive avatar on the server, against the naive avatar.

    python benchmarks/bench_planner.py              # 300 s of a 5-person ring, ca_plan_obs.pt

The server's avatar host calls its controller 2-3 times per 25 ms tick (substeps of the policy's
0.01 s). A ``ca_plan_v1`` avatar fits its model and simulates its candidates in chunks spread over
those calls (``chunk_steps``), so what matters for the tick is the cost of one call while a plan
is running, not the cost of a whole plan. Both controllers get the same phases (a 5-human group
with the avatar, simulated beforehand). Reported: mean, p99 and max µs per call, the ratio to the
naive avatar's mean, the number of plans and the CPU time of one whole plan.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from chronos_py.core.controller import Capability, supports


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=300.0, help="simulated session length (s)")
    ap.add_argument("--policy", default="ca_plan_obs.pt")
    args = ap.parse_args()

    from chronos_py.core import graphs
    from chronos_py.core.avatars import NaiveController
    from chronos_py.core.simulation import simulate_group
    from chronos_py.policy.runtime import load_policy

    n, dt = 5, 0.01
    steps = int(round(args.seconds / dt))
    K = 0.25 * graphs.with_avatar(graphs.make_graph("ring", n))
    rng = np.random.default_rng(0)
    means = rng.uniform(3.5, 4.8, (1, n))

    class Freq:
        def __call__(self, k):
            return means + 0.3 * rng.standard_normal(means.shape)

    res = simulate_group(K, rng.uniform(-np.pi, np.pi, (1, n + 1)), Freq(), steps, dt, NaiveController(),
                         delay_steps=np.full(n, 20), store=True)
    theta = res.theta  # (steps + 1, 1, n + 1)
    obs = np.r_[np.ones(n, bool), False]

    def timed(ctrl):
        ctrl.reset(1)
        if supports(ctrl, Capability.COUPLING):
            ctrl.bind_coupling(K)
        out = np.empty(steps)
        for k in range(steps):
            t0 = time.perf_counter_ns()
            ctrl.step(theta[k], obs, dt)
            out[k] = time.perf_counter_ns() - t0
        return out / 1e3  # µs

    naive = timed(NaiveController())
    planner = load_policy(args.policy).make_controller()
    plan = timed(planner)
    busy = plan[int(30.0 / dt):]  # after the warm-up: plans run
    report = {
        "machine": f"{platform.machine()}, {platform.python_version()}",
        "policy": args.policy, "seconds": args.seconds, "plans": planner.plans,
        "naive_us": {"mean": float(naive.mean()), "p99": float(np.percentile(naive, 99)), "max": float(naive.max())},
        "planner_us": {"mean": float(plan.mean()), "p99": float(np.percentile(plan, 99)), "max": float(plan.max())},
        "planner_after_warmup_us": {"mean": float(busy.mean()), "p99": float(np.percentile(busy, 99)),
                                    "max": float(busy.max())},
        "ratio_mean_vs_naive": float(plan.mean() / naive.mean()),
        "cpu_per_plan_ms": float((plan.sum() - naive.sum()) / 1e3 / max(planner.plans, 1)),
    }
    print(json.dumps(report, indent=2))
    print(f"planner {report['planner_us']['mean']:.0f} µs per call (p99 {report['planner_us']['p99']:.0f}, "
          f"max {report['planner_us']['max']:.0f}) = {report['ratio_mean_vs_naive']:.1f}x the naive avatar's "
          f"{report['naive_us']['mean']:.0f} µs; {planner.plans} plans of {report['cpu_per_plan_ms']:.0f} ms CPU each")


if __name__ == "__main__":
    main()
