"""What the lead-DQN's regimes can reach: every constant regime against the naive avatar.

    python research/constant_regimes.py [--seconds 300 --reps 5 --delays 0 0.1 0.2 0.3 --seed 0]

The ceiling of the default CA's action set on the literature groups (ring + avatar, every
oscillator from pi/2, jitter 0.3 rad/s, humans perceive everyone tau late, as the delay study):
each regime of ``ca_dqn_lead_v1`` - phase-locking a lead of 0 ... 1.5 rad ahead of the observed
humans - held for the whole run by the lead controller, beside a naive twin. Every lead and the
twin see the same noise, repetition by repetition (common random numbers), so a column is the
regime's own effect. Prints <r_net> regime - naive per group and delay, and the best regime.

``--family strong|far_outlier --delays 0.2``: the same on groups drawn by the trainer's sampler
(48 rings of 5, 120 s by default): the strongly coupled family with uniform frequencies, or strong
coupling (0.8-2.5 rad/s) with a cluster (half-width 0.1-2) and one outlier 3-6 rad/s away; prints
the share of groups where some lead beats naive by more than 0.002 and the mean best.

A cell where every column is negative is one where the CA meets "at least the naive avatar" only
by never leading: choosing naive there is the whole task, not choosing a lead.
"""

from __future__ import annotations

import argparse
from dataclasses import fields, replace

import numpy as np
import torch

from chronos_py.core import graphs
from chronos_py.core.kuramoto import coupling_matrix
from chronos_py.policy.lead_dqn import LEADS, N_ACTIONS
from chronos_py.policy.lead_dqn_trainer import (
    GroupBatch,
    LeadDQNConfig,
    run_episode,
    sample_groups,
)
from chronos_py.studies.evaluate_policy import LITERATURE_GROUPS

JITTER = 0.3


class RowRegimes(torch.nn.Module):
    """Q-values (B, N_ACTIONS) that are the one-hot of a fixed regime per row: (B,) int64."""

    def __init__(self, actions: torch.Tensor):
        super().__init__()
        self.actions = actions

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.one_hot(self.actions, N_ACTIONS).to(torch.float32)


class BlockNoise:
    """A Generator stand-in whose standard normals (L * reps, n) repeat one (reps, n) draw L times:
    repetition r sees the same noise under every regime."""

    def __init__(self, blocks: int, rng: np.random.Generator):
        self.blocks, self.rng = blocks, rng

    def standard_normal(self, shape):
        rows, n = shape
        return np.tile(self.rng.standard_normal((rows // self.blocks, n)), (self.blocks, 1))


def lead_gains(cfg: LeadDQNConfig, g: GroupBatch, noise_rng: np.random.Generator, seed: int):
    """Every lead of ``LEADS`` held for a whole run on every group of ``g`` (B groups), all in one
    batch beside naive twins, the noise of group b the same under every lead. Returns
    (d (len(LEADS), B): <r_net> lead - naive, naive <r_net> (B,))."""
    leads, B = len(LEADS), len(g.omega)
    tiled = GroupBatch(*(np.concatenate([getattr(g, f.name)] * leads) for f in fields(GroupBatch)))
    actions = torch.arange(1, N_ACTIONS).repeat_interleave(B)
    _, _, _, r_ca, r_nv = run_episode(cfg, tiled, RowRegimes(actions), 0.0, np.random.default_rng(seed),
                                      BlockNoise(leads, noise_rng))
    return (r_ca - r_nv).reshape(leads, B), r_nv[:B]


def regime_table(seconds: float, reps: int, delays, seed: int) -> list[dict]:
    """Per group and delay: {group, delay_s, naive, d: [<r_net> lead k - naive for k in LEADS]}."""
    cfg = replace(LeadDQNConfig(), episode_seconds=seconds)
    rows = []
    for gi, g in enumerate(LITERATURE_GROUPS):
        n = len(g.omega)
        K = coupling_matrix(graphs.with_avatar(graphs.ring(n)), g.edge_gain, "none")
        for tau in delays:
            batch = GroupBatch(np.repeat(K[None], reps, 0), np.repeat(np.asarray(g.omega)[None], reps, 0),
                               np.full(reps, JITTER), np.full((reps, n), int(round(tau / cfg.dt))),
                               np.full((reps, n + 1), np.pi / 2))
            d, r_nv = lead_gains(cfg, batch, np.random.default_rng([seed, gi]), seed)
            rows.append({"group": g.key, "delay_s": float(tau), "naive": float(r_nv.mean()),
                         "d": [float(x) for x in d.mean(axis=1)]})
    return rows


FAMILIES = {
    "strong": dict(strong_probability=1.0),
    "far_outlier": dict(outlier_probability=1.0, outlier_offset=(3.0, 6.0), cluster_spread=(0.1, 2.0),
                        coupling=(0.8, 2.5)),
}


def family_table(family: str, groups: int, seconds: float, delays, seed: int) -> list[dict]:
    """Per delay: {delay_s, share (best lead > naive + 0.002), mean_best, d: (leads, groups) list}."""
    rows = []
    for tau in delays:
        cfg = replace(LeadDQNConfig(), groups=groups, episode_seconds=seconds, ring_probability=1.0,
                      zero_delay_probability=0.0, delay_seconds=(tau, tau), delay_spread_s=0.0,
                      random_phase_probability=0.0, jitter_std=(JITTER, JITTER), **FAMILIES[family])
        g = sample_groups(cfg, 5, np.random.default_rng(seed))
        d, _ = lead_gains(cfg, g, np.random.default_rng([seed, 1]), seed)
        best = d.max(axis=0)
        rows.append({"delay_s": float(tau), "share": float((best > 0.002).mean()),
                     "mean_best": float(best.mean()), "d": d.tolist()})
    return rows


def markdown(rows: list[dict]) -> str:
    head = " | ".join(f"lead {x:g}" for x in LEADS)
    out = [f"| group | τ (s) | naive ⟨r_net⟩ | {head} | best |",
           "|---|---|---|" + "---|" * len(LEADS) + "---|"]
    for r in rows:
        k = int(np.argmax(r["d"]))
        best = f"lead {LEADS[k]:g} ({r['d'][k]:+.4f})" if r["d"][k] > 0 else "naive"
        out.append(f"| {r['group']} | {r['delay_s']:g} | {r['naive']:.4f} | "
                   + " | ".join(f"{x:+.4f}" for x in r["d"]) + f" | {best} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=None, help="300 (literature), 120 (--family)")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--delays", type=float, nargs="+", default=[0.0, 0.1, 0.2, 0.3])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--family", choices=sorted(FAMILIES), help="sampled groups instead of the literature")
    ap.add_argument("--groups", type=int, default=48, help="with --family")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    if a.family:
        for r in family_table(a.family, a.groups, a.seconds or 120.0, a.delays, a.seed):
            mean = np.mean(r["d"], axis=1)
            print(f"{a.family}, tau {r['delay_s']:g} s: mean per lead "
                  + " ".join(f"{x:+.4f}" for x in mean)
                  + f"; some lead > naive + 0.002 in {r['share']:.0%} of groups, mean best {r['mean_best']:+.4f}")
        return 0
    print(markdown(regime_table(a.seconds or 300.0, a.reps, a.delays, a.seed)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
