"""Benchmark the default CA: one avatar step for a group of 5 (<= 50 us p99) and its training (<= 30 min).

    .venv/bin/python benchmarks/bench_train.py                      # step latency + full training
    .venv/bin/python benchmarks/bench_train.py --iterations 10      # training extrapolated from 10
    .venv/bin/python benchmarks/bench_train.py --skip-training      # step latency only
    .venv/bin/python benchmarks/bench_train.py --skip-training --paced-seconds 30  # and at 40 Hz
    .venv/bin/python benchmarks/bench_train.py --paper --episodes 50  # the paper's DQN (<= 5 min)

Step latency: the default policy's controller (TorchScript, ``torch.set_num_threads(1)``) for one
group of 5 humans in a ring with the avatar connected to all, 20 000 steps of 0.01 s on moving
phases, each ``step`` call timed; the same-run baseline is the naive avatar stepped on the same
phases. Prints p50 / p99 / max of both and the ratio.

Paced (``--paced-seconds``, the server's situation): the same controllers stepped at 40 Hz with
dt 0.025 s, the process sleeping between steps as the coordinator's tick does (its
``TickPacer``: sleep, then spin the last 0.2 ms); the CA decides
every 40th step. Baselines in the same run: the naive avatar's step a third of a period later, and
one torch operation (``x + 1`` on a (1, 18) tensor) two thirds later, after the same kind of
pause: the least any TorchScript call costs once the process has slept. A step that is fast back to back can be several times
slower after a pause (caches and branch predictors refilled), so this is the figure to read for the
tick, the tight loop's for the arithmetic.

Training: ``train`` of the default's YAML with the same settings, ``--iterations`` of them (all by
default), with its progress bar; prints the wall time, the extrapolation to the YAML's iteration
count against the 30-minute budget, and the same-run baseline: the simulation alone (the
iterations' episodes with random regimes, no network, no gradient steps).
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

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_YAML = ROOT / "policies" / "ca_dqn_lead.yaml"
DEFAULT_POLICY = "ca_dqn_lead.pt"
STEP_BUDGET_US = 50.0
TRAIN_BUDGET_S = 1800.0


def _phases(steps: int, n: int = 5, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    w = np.r_[rng.uniform(3.8, 4.6, n), 4.2]
    th = rng.uniform(-np.pi, np.pi, n + 1) + 0.01 * w * np.arange(steps)[:, None]
    return np.angle(np.exp(1j * th))[:, None, :]  # (steps, 1, n + 1)


def _decision_every(ctrl, dt: float) -> int:
    """Steps of ``dt`` between the module's decisions (the lead kind's ``decision_s``; 0: none)."""
    return round(float(getattr(getattr(ctrl, "params", None), "decision_s", 0.0)) / dt)


def _time_steps(ctrl, phases: np.ndarray, observed: np.ndarray) -> np.ndarray:
    ctrl.reset(1)
    out = np.empty(len(phases))
    for k, th in enumerate(phases):
        t = time.perf_counter_ns()
        ctrl.step(th, observed, 0.01)
        out[k] = time.perf_counter_ns() - t
    return out[1000:] / 1e3  # us, after a warm-up


def bench_step(policy: str, steps: int) -> None:
    import torch

    from chronos_py.core import graphs
    from chronos_py.core.avatars import NaiveController
    from chronos_py.core.controller import Capability, supports
    from chronos_py.core.kuramoto import coupling_matrix
    from chronos_py.policy.runtime import load_policy

    torch.set_num_threads(1)
    pol = load_policy(policy)
    ctrl = pol.make_controller()
    if supports(ctrl, Capability.COUPLING):
        ctrl.bind_coupling(coupling_matrix(graphs.with_avatar(graphs.ring(5)), 0.25, "none"))
    ph = _phases(steps)
    obs = np.r_[np.ones(5, bool), False]
    base = _time_steps(NaiveController(), ph, obs)
    ca = _time_steps(ctrl, ph, obs)
    for name, t in (("naive avatar (baseline)", base), (f"{pol.name} ({pol.kind})", ca)):
        print(f"step, group of 5, {name}: p50 {np.percentile(t, 50):.1f} us, "
              f"p99 {np.percentile(t, 99):.1f} us, max {t.max():.0f} us")
    every = _decision_every(ctrl, 0.01)
    if every > 0:  # the lead kind decides every decision_s: those steps run the module
        dec = (np.arange(1000, steps) % every) == 0
        print(f"  of which decision steps ({dec.mean():.1%} of the steps): p50 "
              f"{np.percentile(ca[dec], 50):.1f} us, p99 {np.percentile(ca[dec], 99):.1f} us; the "
              f"other steps: p50 {np.percentile(ca[~dec], 50):.1f} us, p99 {np.percentile(ca[~dec], 99):.1f} us")
    p99 = np.percentile(ca, 99)
    print(f"ratio CA / naive: p50 {np.percentile(ca, 50) / np.percentile(base, 50):.2f}x, "
          f"p99 {p99 / np.percentile(base, 99):.2f}x; CA p99 {p99:.1f} us against the "
          f"{STEP_BUDGET_US:.0f} us budget ({'within' if p99 <= STEP_BUDGET_US else 'OVER'})")


def bench_paced(policy: str, seconds: float, period_s: float = 0.025) -> dict:
    """Time the steps at the server's rate (see the module's docstring); prints the figures and
    returns them (us): ``{"ca", "naive", "torch_op", "decision", "other"}`` each ``(p50, p99)``,
    and ``"steps"``, ``"decision_share"``."""
    import torch

    from chronos_py.core import graphs
    from chronos_py.core.avatars import NaiveController
    from chronos_py.core.controller import Capability, supports
    from chronos_py.core.kuramoto import coupling_matrix
    from chronos_py.policy.runtime import load_policy
    from chronos_py.server.clock import TickPacer

    torch.set_num_threads(1)
    pol = load_policy(policy)
    ctrl, naive = pol.make_controller(), NaiveController()
    if supports(ctrl, Capability.COUPLING):
        ctrl.bind_coupling(coupling_matrix(graphs.with_avatar(graphs.ring(5)), 0.25, "none"))
    warm = 40
    steps = warm + round(seconds / period_s)
    rng = np.random.default_rng(0)
    w = np.r_[rng.uniform(3.8, 4.6, 5), 4.2]
    th0 = rng.uniform(-np.pi, np.pi, 6)
    obs = np.r_[np.ones(5, bool), False]
    ctrl.reset(1)
    naive.reset(1)
    x = torch.zeros((1, 18))
    ca_us, nv_us, op_us = np.empty(steps), np.empty(steps), np.empty(steps)
    pacer = TickPacer(1.0 / period_s)  # the coordinator's: sleeps, then spins the last 0.2 ms
    period_ns = pacer.period_ns
    for k in range(steps):
        th = np.angle(np.exp(1j * (th0 + period_s * w * k)))[None, :]
        base = pacer.deadline(k)
        pacer.sleep_until(base)
        t = time.perf_counter_ns()
        ctrl.step(th, obs, period_s)
        ca_us[k] = time.perf_counter_ns() - t
        pacer.sleep_until(base + period_ns // 3)
        t = time.perf_counter_ns()
        naive.step(th, obs, period_s)
        nv_us[k] = time.perf_counter_ns() - t
        pacer.sleep_until(base + 2 * period_ns // 3)
        t = time.perf_counter_ns()
        x + 1.0
        op_us[k] = time.perf_counter_ns() - t
    ca_us, nv_us, op_us = (a[warm:] / 1e3 for a in (ca_us, nv_us, op_us))

    def pct(a):
        return f"p50 {np.percentile(a, 50):.1f} us, p99 {np.percentile(a, 99):.1f} us"

    print(f"paced at {1 / period_s:.0f} Hz, {len(ca_us)} steps of dt {period_s} s, sleeping between:")
    print(f"  one torch op after the pause (floor of any TorchScript call): {pct(op_us)}")
    print(f"  naive avatar (baseline): {pct(nv_us)}")
    print(f"  {pol.name}: {pct(ca_us)}")
    every = _decision_every(ctrl, period_s)
    if every > 0:
        dec = (np.arange(warm, steps) % every) == 0
        print(f"  of which decision steps ({dec.mean():.1%}): {pct(ca_us[dec])}; the other steps: "
              f"{pct(ca_us[~dec])}")
    p99 = np.percentile(ca_us, 99)
    print(f"  ratio CA / naive p99 {p99 / np.percentile(nv_us, 99):.2f}x; CA p99 {p99:.1f} us against "
          f"the {STEP_BUDGET_US:.0f} us budget ({'within' if p99 <= STEP_BUDGET_US else 'OVER'}); "
          f"the torch op alone: p50 {np.percentile(op_us, 50) / STEP_BUDGET_US:.2f} of the budget")
    both = lambda a: (float(np.percentile(a, 50)), float(np.percentile(a, 99)))
    out = {"steps": len(ca_us), "ca": both(ca_us), "naive": both(nv_us), "torch_op": both(op_us)}
    if every > 0:
        out.update(decision_share=float(dec.mean()), decision=both(ca_us[dec]), other=both(ca_us[~dec]))
    return out


def bench_training(config: str, iterations: int | None) -> None:
    from chronos_py.cli.train import load_config
    from chronos_py.policy import lead_dqn_trainer as T

    cfg = load_config(config)
    full = cfg.iterations
    run = replace(cfg, iterations=iterations or full, time_budget_s=float("inf"))
    # baseline: the same episodes with random regimes, no network and no gradient steps
    g_rng, n_rng, x_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(run.seed).spawn(3))
    t0 = time.perf_counter()
    for it in range(run.iterations):
        g = T.sample_groups(run, int(run.n_humans[it % len(run.n_humans)]), g_rng)
        T.run_episode(run, g, None, 1.0, x_rng, n_rng)
    tb = time.perf_counter() - t0
    print(f"baseline (simulation only, {run.iterations} iterations of {run.groups} groups x "
          f"{run.episode_seconds:.0f} s, random regimes): {tb:.1f} s")
    res = T.train(run)
    tt = res.wall_seconds
    est = tt * full / res.iterations
    print(f"training ({res.iterations} iterations, {res.gradient_steps} gradient steps, "
          f"{res.transitions} transitions): {tt:.1f} s; ratio training / baseline {tt / tb:.2f}x")
    print(f"{full} iterations: {est:.0f} s = {est / TRAIN_BUDGET_S:.2f} of the 30-minute budget "
          f"({'within' if est <= TRAIN_BUDGET_S else 'OVER'}; the YAML's time_budget_s "
          f"{cfg.time_budget_s:.0f} s stops it regardless)")


def bench_paper(episodes: int) -> None:
    from chronos_py.cli.train import load_config
    from chronos_py.policy.env import VecAvatarEnv
    from chronos_py.policy.trainer import train

    cfg = replace(load_config(ROOT / "policies" / "ca_dqn_paper.yaml"), eval_seconds=0.0,
                  episodes=episodes)
    env = VecAvatarEnv(cfg.env, 1)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for ep in range(episodes):
        env.reset(seed=ep)
        for _ in range(cfg.env.episode_steps):
            env.step(rng.integers(0, 11, size=1))
    tb = time.perf_counter() - t0
    res = train(cfg)
    full = res.wall_seconds * 500 / episodes
    print(f"paper DQN: baseline {tb:.1f} s, training {res.wall_seconds:.1f} s "
          f"({res.wall_seconds / tb:.2f}x); 500 episodes {full:.0f} s of the 300 s budget")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default=DEFAULT_POLICY, help="policy whose step is timed")
    ap.add_argument("--config", default=str(DEFAULT_YAML), help="training YAML (algorithm dqn_lead)")
    ap.add_argument("--iterations", type=int, default=None, help="train this many (default: all)")
    ap.add_argument("--steps", type=int, default=20000, help="timed avatar steps")
    ap.add_argument("--paced-seconds", type=float, default=0.0,
                    help="also step at 40 Hz for this long, sleeping between steps (the server's tick)")
    ap.add_argument("--skip-training", action="store_true")
    ap.add_argument("--paper", action="store_true", help="also the paper's DQN training")
    ap.add_argument("--episodes", type=int, default=500, help="with --paper: its episodes")
    args = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"load avg {os.getloadavg()[0]:.2f}; python {sys.version.split()[0]}")
    bench_step(args.policy, args.steps)
    if args.paced_seconds > 0:
        bench_paced(args.policy, args.paced_seconds)
    if not args.skip_training:
        bench_training(args.config, args.iterations)
    if args.paper:
        bench_paper(args.episodes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
