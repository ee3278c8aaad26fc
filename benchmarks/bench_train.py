"""Benchmark: the paper's DQN training (500 episodes of 5 s) must run in <= 5 min on 2 CPU cores.

    .venv/bin/python benchmarks/bench_train.py            # full: the shipped ca_dqn_paper.yaml
    .venv/bin/python benchmarks/bench_train.py --episodes 50

Measures, in the same run: (1) the baseline - the same number of episodes of the same
environment driven by random actions (the simulation cost alone, no network), and (2) the full
training of policies/ca_dqn_paper.yaml. Prints the absolute wall times, the ratio training /
baseline, and the training time against the 300 s budget (extrapolated linearly when
``--episodes`` < 500).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from chronos_py.cli.train import load_config
from chronos_py.policy.env import VecAvatarEnv
from chronos_py.policy.trainer import train

ROOT = Path(__file__).resolve().parent.parent


def baseline(cfg, episodes: int) -> float:
    env = VecAvatarEnv(cfg.env, 1)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for ep in range(episodes):
        env.reset(seed=ep)
        for _ in range(cfg.env.episode_steps):
            env.step(rng.integers(0, 11, size=1))
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default=str(ROOT / "policies" / "ca_dqn_paper.yaml"))
    ap.add_argument("--episodes", type=int, default=500)
    args = ap.parse_args()
    cfg = replace(load_config(args.config), eval_seconds=0.0)
    cfg = replace(cfg, episodes=args.episodes)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"load avg {os.getloadavg()[0]:.2f}; python {sys.version.split()[0]}")
    tb = baseline(cfg, args.episodes)
    print(f"baseline (env only, random actions, {args.episodes} episodes): {tb:.1f} s")
    res = train(cfg)
    tt = res.wall_seconds
    full = tt * 500 / args.episodes
    print(f"training ({args.episodes} episodes, {res.gradient_steps} gradient steps, "
          f"{res.transitions} transitions): {tt:.1f} s")
    print(f"ratio training / baseline: {tt / tb:.2f}x")
    print(f"500 episodes: {full:.1f} s = {full / 300:.2f} of the 5-minute budget "
          f"({'within' if full <= 300 else 'OVER'} budget)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
