"""Choose the lead DQN's decision margin on training-distribution groups (never the literature groups).

    python research/select_lead_margin.py policies/ca_dqn_lead.pt --margins 0 0.05 0.1 0.2 0.3

The trained network of the file, behind each margin (``MarginQ``), runs greedily on groups drawn
by the trainer's own sampler (``sample_groups`` with the file's training config) beside naive
twins under the same noise: with no delay (``zero_delay_probability`` 1) and with one
(``zero_delay_probability`` 0, tau U[0, 0.35] s). Every margin sees the same groups and noise.
Prints, per margin and condition, the mean <r_net> of CA - naive over the episode and over its
first 30 s, and the share of the groups where the CA is below the naive avatar.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from chronos_py.policy import load_policy
from chronos_py.policy.lead_dqn_trainer import (MarginQ, config_from_dict, folded_from_module,
                                                run_episode, sample_groups)


def score(policy_path: str, margins, switch: float, groups: int, seconds: float, seed: int):
    pol = load_policy(policy_path)
    cfg = config_from_dict(dict(pol.metadata["training_config"]))
    cfg = replace(cfg, groups=groups, episode_seconds=seconds)
    net = folded_from_module(pol.module)
    rows = []
    for cond, p0 in (("no delay", 1.0), ("delay U[0,0.35] s", 0.0)):
        c = replace(cfg, zero_delay_probability=p0)
        for n in c.n_humans:
            ss = np.random.SeedSequence([seed, int(n), int(p0)])
            g = sample_groups(c, int(n), np.random.default_rng(ss.spawn(1)[0]))
            for m in margins:
                q = MarginQ(net, m, switch).eval()
                _, a, rew, r_ca, r_nv = run_episode(c, g, q, 0.0, np.random.default_rng(1),
                                                    np.random.default_rng([seed, int(n), 7]))
                first = rew[: int(30 / c.controller_params().decision_s)].mean(axis=0)
                rows.append({"condition": cond, "n": int(n), "margin": m,
                             "diff": (r_ca - r_nv).tolist(), "diff30": first.tolist(),
                             "naive_share": float((a == 0).mean())})
    return rows


def summarise(rows) -> str:
    out = ["| margin | condition | CA − naive (mean) | first 30 s | groups below naive | naive share |",
           "|---|---|---|---|---|---|"]
    keys = sorted({(r["margin"], r["condition"]) for r in rows})
    for m, cond in keys:
        sel = [r for r in rows if r["margin"] == m and r["condition"] == cond]
        d = np.concatenate([r["diff"] for r in sel])
        d30 = np.concatenate([r["diff30"] for r in sel])
        ns = np.mean([r["naive_share"] for r in sel])
        out.append(f"| {m:g} | {cond} | {d.mean():+.4f} | {d30.mean():+.4f} | "
                   f"{(d < -1e-4).mean():.2f} | {ns:.2f} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy")
    ap.add_argument("--margins", type=float, nargs="+", default=[0.0, 0.05, 0.1, 0.2, 0.3])
    ap.add_argument("--switch", type=float, default=0.0, help="switch margin for every run")
    ap.add_argument("--groups", type=int, default=32, help="groups per group size and condition")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--json", type=Path, default=None, help="write the per-group rows here")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    rows = score(a.policy, a.margins, a.switch, a.groups, a.seconds, a.seed)
    if a.json:
        a.json.write_text(json.dumps(rows))
    print(summarise(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
