"""Score lead-DQN policy files on training-distribution groups (never the literature groups).

    python research/validate_lead.py A.pt B.pt ... [--groups 32 --seconds 60 --seed 1000]

Model selection without the test: each file's network runs greedily on groups drawn by the
trainer's own sampler (``sample_groups`` with the first file's training config) beside naive twins
under the same noise, 32 groups each of 5 and 7 humans, 60 s, once with no delay
(``zero_delay_probability`` 1) and once with one (0: tau U[0, 0.35] s); every file sees the same
groups and noise. Per file, over the 128 group-episodes, d = <r_net> CA - naive per group: the
mean of d over the episode and over its first 30 s, "fit" = mean d + 3 * mean min(d, 0) (the
weight the plan trainer puts on the groups the CA loses) over each, the share of groups below
naive (d < -1e-4) and the naive share of the decisions.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
import torch

from chronos_py.policy import load_policy
from chronos_py.policy.lead_dqn_trainer import config_from_dict, run_episode, sample_groups


def score(path: str, cfg, seconds_first: float, seed: int) -> dict:
    net = load_policy(path).module
    d, d30, naive = [], [], []
    for p0 in (1.0, 0.0):
        c = replace(cfg, zero_delay_probability=p0)
        for n in c.n_humans:
            g = sample_groups(c, int(n), np.random.default_rng(np.random.SeedSequence([seed, int(n), int(p0)]).spawn(1)[0]))
            _, a, rew, r_ca, r_nv = run_episode(c, g, net, 0.0, np.random.default_rng(1),
                                                np.random.default_rng([seed, int(n), 7]))
            d.append(r_ca - r_nv)
            d30.append(rew[: int(seconds_first / c.controller_params().decision_s)].mean(axis=0))
            naive.append(float((a == 0).mean()))
    d, d30 = np.concatenate(d), np.concatenate(d30)
    fit = lambda x: float(x.mean() + 3.0 * np.minimum(x, 0.0).mean())  # noqa: E731
    return {"mean": float(d.mean()), "mean30": float(d30.mean()), "fit": fit(d), "fit30": fit(d30),
            "below": float((d < -1e-4).mean()), "naive_share": float(np.mean(naive))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policies", nargs="+")
    ap.add_argument("--groups", type=int, default=32, help="groups per group size and condition")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=1000)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    cfg = config_from_dict(dict(load_policy(a.policies[0]).metadata["training_config"]))
    cfg = replace(cfg, groups=a.groups, episode_seconds=a.seconds)
    print("| policy | mean CA − naive | first 30 s | fit | fit, first 30 s | groups below naive | naive share |")
    print("|---|---|---|---|---|---|---|")
    for p in a.policies:
        r = score(p, cfg, 30.0, a.seed)
        print(f"| {p.rsplit('/', 1)[-1]} | {r['mean']:+.4f} | {r['mean30']:+.4f} | {r['fit']:+.4f} | "
              f"{r['fit30']:+.4f} | {r['below']:.2f} | {r['naive_share']:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
